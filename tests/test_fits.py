"""Certified recovery of known parameters by the fits, and honest intervals."""

from __future__ import annotations

import numpy as np
import pytest
from taplab.analysis import fits
from taplab.workflow.errors import InputError


def test_stretched_exponential_exact_data_recovered():
    t = np.unique(np.round(np.logspace(0, 3, 25)))
    g = fits.stretched_exponential(t, 37.0, 0.8)
    r = fits.fit_stretched_exponential(t, g)
    # Noise-free data: only the optimiser tolerance (~1e-8 relative) separates the fit from
    # the truth; 1e-5 leaves margin for the bounded trust-region steps.
    assert r.success
    assert r["tau"] == pytest.approx(37.0, rel=1e-5)
    assert r["alpha"] == pytest.approx(0.8, rel=1e-5)


def test_stretched_exponential_noisy_data_within_errors():
    rng = np.random.default_rng(11)
    t = np.unique(np.round(np.logspace(0, 3, 30)))
    tau, alpha, noise = 120.0, 0.7, 0.01
    g = fits.stretched_exponential(t, tau, alpha) + rng.normal(0, noise, t.size)
    r = fits.fit_stretched_exponential(t, g, np.full(t.size, noise), sigma_floor=0.0)
    # With the true noise as weights the estimates are within 3 standard errors (99.7 %);
    # the errors themselves are a few percent here, so also check a 10 % absolute window.
    assert abs(r["tau"] - tau) < 3 * r.error("tau")
    assert abs(r["alpha"] - alpha) < 3 * r.error("alpha")
    assert r["tau"] == pytest.approx(tau, rel=0.1)
    assert r["alpha"] == pytest.approx(alpha, rel=0.1)
    # chi2/dof of a correct model with correct errors: 1 +- sqrt(2/dof) = 1 +- 0.27.
    assert 0.3 < r.reduced_chi2 < 2.0


def test_stretched_exponential_flags_undecayed_data():
    t = np.arange(1, 10)
    g = fits.stretched_exponential(t, 1e5, 0.8)
    r = fits.fit_stretched_exponential(t, g)
    assert not r.success and "lower bound" in r.message


def test_power_law_recovers_beta_and_interval_covers():
    rng = np.random.default_rng(7)
    tw = np.logspace(0, 4, 12)
    beta, rel = 1.2, 0.2
    hits = 0
    trials = 300
    for _ in range(trials):
        tau = 5.0 * tw**beta * np.exp(rng.normal(0, rel, tw.size))
        r = fits.fit_power_law(tw, tau, rel * tau)
        lo, hi = r.ci["beta"]
        hits += lo <= beta <= hi
    # The 95 % interval must cover the truth in 95 % of trials; the binomial sd over 300
    # trials is 1.3 %, so [0.91, 0.99] is a 3-sigma window.
    assert 0.91 <= hits / trials <= 0.99
    r = fits.fit_power_law(tw, 5.0 * tw**beta)
    # Exact data: linear least squares in logs recovers beta to round-off.
    assert r["beta"] == pytest.approx(beta, rel=1e-10)
    assert r.predict(10.0) == pytest.approx(5.0 * 10**beta, rel=1e-10)


def test_power_law_needs_three_points():
    with pytest.raises(InputError, match=r"power_law\.n_points"):
        fits.fit_power_law([1, 2], [1, 2])


def test_knight_law_recovered_from_exact_curve():
    n = np.unique(np.round(np.logspace(0, 4, 40)))
    truth = dict(phi_f=0.66, dphi=0.07, B=0.35, n0=20.0)
    phi = fits.knight_law(n, **truth)
    r = fits.fit_knight(n, phi)
    assert r.success
    # Exact data and a 4-parameter law that is identifiable over 4 decades of n: the curve is
    # reproduced to 1e-6 in phi and the parameters to 1 % (B and n0 correlate strongly).
    assert np.max(np.abs(r.predict(n) - phi)) < 1e-6
    for k, v in truth.items():
        assert r[k] == pytest.approx(v, rel=0.01), k


def test_stretched_compaction_recovered_and_beats_knight_on_its_own_data():
    n = np.unique(np.round(np.logspace(0, 4, 40)))
    truth = dict(phi_f=0.64, phi_0=0.58, n0=300.0, b=0.5)
    rng = np.random.default_rng(2)
    phi = fits.compaction_stretched(n, **truth) + rng.normal(0, 2e-4, n.size)
    err = np.full(n.size, 2e-4)
    r = fits.fit_compaction_stretched(n, phi, err)
    k = fits.fit_knight(n, phi, err)
    # Noise 2e-4 on a 0.06 rise: parameters within 3 standard errors.
    for name, v in truth.items():
        assert abs(r[name] - v) < 3 * r.error(name), name
    assert r.aic <= k.aic + 2  # the generating law is not worse than the other one


def test_weighted_mean_uses_scatter_when_larger():
    m = fits.weighted_mean([0.6, 1.0], [0.01, 0.01])
    # Internal error 0.007, external error 0.2 (half the difference): the latter is used.
    assert m["value"] == pytest.approx(0.8)
    assert m["err"] == pytest.approx(0.2, rel=1e-9)


def test_stretched_exponential_flags_decay_faster_than_first_lag():
    t = np.arange(1, 10)
    r = fits.fit_stretched_exponential(t, fits.stretched_exponential(t, 0.01, 0.8))
    assert not r.success and "upper bound" in r.message


def test_compaction_fit_flags_an_asymptote_at_the_bound():
    # A straight rise in ln n never saturates: Knight's phi_f runs to the crystal bound.
    n = np.arange(1, 40.0)
    r = fits.fit_knight(n, 0.59 + 0.004 * np.log(n))
    assert not r.success and "bound" in r.message


def test_stretched_exponential_refuses_to_extrapolate_tau():
    # g falls from 1 to 0.83 over the lags: a tau of 1000 taps would be pure extrapolation.
    t = np.arange(1, 101.0)
    r = fits.fit_stretched_exponential(t, fits.stretched_exponential(t, 1000.0, 0.8))
    assert not r.success and "extrapolated" in r.message
