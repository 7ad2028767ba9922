"""The trap model against synthetic DEM measurements whose parameters are known."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import special
from taplab.analysis import model_compare as mc
from taplab.analysis import model_runs as mr
from taplab.analysis.trap import model as trap_model
from taplab.workflow.errors import InputError


def _paper_F(x, tw):
    return trap_model.TrapModel(x, 1.0, 1.0).solve(tw, clock="taps").F


def test_dsigma_recovered_from_binomial_yields():
    # F(t_w) of the paper's model at x = dsigma/(mu sigma0) = 0.05 over 150 taps, then each
    # tap's yield count drawn binomially on 20000 contacts, as a DEM pack would give.
    rng = np.random.default_rng(1)
    x, n_c = 0.05, 20000
    tw = np.arange(150.0)
    F = rng.binomial(n_c, _paper_F(x, tw)) / n_c
    c = mc.DEMContacts(tw=tw, F=F, n_contacts=np.full(tw.size, n_c), sigma0=2e-4, mu=0.5)
    s = mr.fit_paper_model(c)
    lo, hi = s.params["dsigma_over_sigma0_ci95"]
    # 150 taps with 1-3 % binomial noise each pin x to ~1 %: 5 % is several sigma, and the
    # 95 % interval must hold the truth. Deviance/dof of the true model: 1 +- 0.12
    # (sqrt(2/149)); [0.6, 1.4] is > 3 sigma.
    assert s.params["dsigma_over_sigma0"] == pytest.approx(x, rel=0.05)
    assert lo <= x <= hi
    assert 0.6 < s.reduced_chi2 < 1.4
    # dsigma in newtons carries the DEM's mu sigma0 back.
    assert s.params["dsigma_N"] == pytest.approx(s.params["dsigma_over_sigma0"] * 1e-4)


def test_parameter_free_prediction_reproduces_the_model_from_its_own_tables():
    # Depth statistics that the paper's model itself would produce: omega = exp(-u/dsigma)
    # exactly per bin and rho_rej = E1(u)/1 (its depth marginal). Fed back through the table
    # interface, the prediction must agree with the paper's solution up to the binning.
    x = 0.1
    edges = np.concatenate([[0.0], np.geomspace(1e-4, 5.0, 80)])
    u = 0.5 * (edges[1:] + edges[:-1])
    n_bin = np.full(u.size, 1e6)
    rho = special.exp1(u)
    tw = np.arange(100.0)
    c = mc.DEMContacts(tw=tw, F=_paper_F(x, tw), n_contacts=np.full(tw.size, 1e5),
                       sigma0=1.0, mu=1.0, depth_edges=edges, n_in_bin=n_bin,
                       n_yielded=n_bin * np.exp(-u / x), rho_rej=rho)
    s = mr.predict_parameter_free(c)
    # 80 geometric bins resolve the log-singular E1 near u = 0; the mass beyond u = 5
    # (1e-4) never yields within 100 taps. Seen: 0.4 % worst error; 1.5 % bounds the binning
    # (the error halves from 80 to 100 bins, so it is the binning, not the solver).
    assert s.rms_log < 0.015
    assert np.max(np.abs(np.log(s.F_model / c.F))) < 0.015


def test_exponential_yield_recovered_and_a_gaussian_rejected():
    rng = np.random.default_rng(2)
    edges = np.linspace(0, 1.0, 21)
    u = 0.5 * (edges[1:] + edges[:-1])
    n = np.full(u.size, 4000)
    ds = 0.12
    k = rng.binomial(n, np.exp(-u / ds))
    base = dict(tw=np.arange(3.0), F=np.full(3, 0.1), n_contacts=np.full(3, 1e4), sigma0=1.0,
                mu=1.0, depth_edges=edges, rho_rej=np.ones(u.size))
    r = mc.check_exponential_yield(mc.DEMContacts(n_in_bin=n, n_yielded=k, **base))
    f = r["fixed_amplitude"]
    # 4000 contacts per bin: dsigma to ~1 %; 5 % is a safe multiple of it.
    assert f["dsigma_over_sigma0"] == pytest.approx(ds, rel=0.05)
    assert f["dsigma_over_sigma0_ci95"][0] <= ds <= f["dsigma_over_sigma0_ci95"][1]
    assert r["holds"]
    k2 = rng.binomial(n, np.exp(-((u / 0.3) ** 2)))
    r2 = mc.check_exponential_yield(mc.DEMContacts(n_in_bin=n, n_yielded=k2, **base))
    # A Gaussian decay on 80000 contacts is rejected by the chi-square at any sane level.
    assert not r2["holds"]


def test_uniform_tangential_check():
    rng = np.random.default_rng(3)
    assert mc.check_uniform_tangential(rng.random(5000))["holds"]
    # sqrt of a uniform has density 2r: mean 2/3 and KS distance 1/4 from the uniform law.
    r = mc.check_uniform_tangential(np.sqrt(rng.random(5000)))
    assert not r["holds"] and r["mean"] == pytest.approx(2 / 3, abs=0.02)
    with pytest.raises(InputError):
        mc.check_uniform_tangential([0.5])


def test_tau_proportional_to_inverse_F_detected():
    tw_all = np.arange(0, 3000.0)
    F = 0.3 / (1 + tw_all)
    tw = np.array([1, 3, 10, 30, 100, 300, 1000.0])
    tau = 2.0 / mc.smoothed_F(tw_all, F, tw)
    r = mc.check_tau_tracks_inverse_F(tw, tau, 0.05 * tau, tw_all, F)
    # tau is 2/F by construction: gamma = 1 to round-off of the log fit.
    assert r["gamma"] == pytest.approx(1.0, abs=1e-9)
    assert r["holds"]


def test_time_scale_needs_continuous_clock():
    c = mc.DEMContacts(tw=np.arange(5.0), F=np.full(5, 0.1), n_contacts=np.full(5, 100.0))
    with pytest.raises(InputError, match="continuous"):
        mr.fit_paper_model(c, clock="taps", fit_time_scale=True)


def test_wilson_interval_contains_zero_count():
    lo, hi = mc.wilson_interval([0, 50], [100, 100])
    # k = 0 of 100: [0, 3.7 %] (z^2/(n + z^2)); k = 50: 50 % +- 9.6 %.
    assert lo[0] == 0 and hi[0] == pytest.approx(0.037, abs=0.001)
    assert lo[1] == pytest.approx(0.404, abs=0.002) and hi[1] == pytest.approx(0.596, abs=0.002)


def test_model_exponents_show_full_aging_at_the_papers_dsigma():
    # The paper: at dsigma = sigma0/20 the time between events grows linearly with t_w. In
    # Bouchaud's trap model tau ~ t_w exactly for x < 1, up to the 1/ln(tau) factor of this
    # rejuvenated law, which tilts the exponent by a few percent over 3 decades (seen: 1.06).
    r = mr.model_exponents(0.05, tws=(10, 100, 1000, 10000), n_lags=25)
    assert 0.95 < r["beta"] < 1.15
    assert 0 < r["alpha_mean"] < 1  # a broad trap spectrum: stretched, not simple, decay


@pytest.mark.parametrize("tw0", [0, 3])
def test_first_tap_check_compares_the_same_tap_on_both_sides(tw0):
    """The DEM's earliest measured tap against the model's yield at that same tap: the
    closed form x ln(1 + 1/x) when it is the stage's first tap, the solved model when the
    schedule kept no state before the first tap(s). With F from the model itself both sides
    agree to the solver's accuracy (1e-6); comparing an aged tap (t_w = 3, F = 0.38 at
    x = 0.3) with the first-tap formula (0.44) would be off by 15 %."""
    x = 0.3
    tw = np.arange(tw0, tw0 + 20.0)
    c = mc.DEMContacts(tw=tw, F=_paper_F(x, tw), n_contacts=np.full(tw.size, 5000.0))
    r = mr.first_tap_check(c, x)
    assert r["t_w"] == tw0
    assert r["F_first_model"] == pytest.approx(r["F_first_dem"], rel=1e-6)
    if tw0 == 0:
        assert r["F_first_model"] == pytest.approx(x * np.log1p(1 / x), rel=1e-12)
    else:
        assert abs(r["F_first_model"] / (x * np.log1p(1 / x)) - 1) > 0.1


def _model_counts(x, tw, edges, n):
    """Expected counts of n normal forces of the paper's model at t_w in the given bins
    (composite midpoint rule, 16 points a bin: independent of force_distributions' 6-point
    Gauss, and open, as the density is not defined at sigma_n = 0)."""
    sol = trap_model.TrapModel(x, 1.0, 1.0).solve(np.array([float(tw)]), clock="taps")
    k = 16
    width = np.diff(edges)
    mids = edges[:-1, None] + (np.arange(k) + 0.5)[None, :] / k * width[:, None]
    mass = sol.normal_distribution(mids.ravel(), float(tw)).reshape(mids.shape).mean(1) * width
    return n * mass / mass.sum()


def test_force_distributions_scores_the_models_own_histograms_and_their_t_w():
    """Histograms that are the model's own at each t_w (expected counts of 20000 forces, no
    noise): chi-square/dof < 0.01 (the two quadratures differ by ~1e-3 of a bin's mass, i.e.
    ~1e-3 chi2 per bin) and the same mean force on both sides (to 1e-3 sigma0). The same
    histograms under the wrong t_w labels (the aged one
    called fresh) are rejected: at x = 0.3 the model depletes weak contacts by t_w = 40."""
    x, n = 0.3, 20000
    edges = np.linspace(0.0, 6.0, 31)
    tws = [0, 40]
    counts = np.array([_model_counts(x, t, edges, n) for t in tws])
    base = dict(tw=np.arange(5.0), F=np.full(5, 0.2), n_contacts=np.full(5, 1e4),
                sigma0=1.0, mu=1.0, force_edges=edges)
    out = mr.force_distributions(mc.DEMContacts(force_tw=np.array(tws, float),
                                                force_counts=counts, **base), x)
    assert out["t_w"] == tws
    for chi2, dof in zip(out["chi2"], out["dof"], strict=True):
        assert chi2 / dof < 0.01
    assert np.allclose(out["mean_model"], out["mean_dem"], atol=1e-3)
    assert out["mean_dem"][1] > out["mean_dem"][0] + 0.05  # the aging shift is there
    swapped = mr.force_distributions(mc.DEMContacts(force_tw=np.array(tws[::-1], float),
                                                    force_counts=counts, **base), x)
    assert min(c2 / d for c2, d in zip(swapped["chi2"], swapped["dof"], strict=True)) > 5
