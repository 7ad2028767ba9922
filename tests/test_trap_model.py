"""The spectral trap-model solver against closed forms, conservation laws and itself."""

from __future__ import annotations

import itertools
import warnings
from fractions import Fraction

import numpy as np
import pytest
from scipy import integrate
from taplab.analysis.trap import forms as trap_forms
from taplab.analysis.trap import inputs as trap_inputs
from taplab.analysis.trap import spectral as trap_spectral
from taplab.analysis.trap.model import AccuracyWarning, NotComputedError, TrapModel
from taplab.workflow.errors import InputError

CLOCKS = ("continuous", "taps")
T_DECADES = np.unique(np.round(np.logspace(0, 6, 25)))


def _reference(x, t, clock, nodes=16, panel=1.0):
    """F from one over-resolved quadrature (no second level, to keep it cheap)."""
    meas = trap_inputs.paper_measures(x, 1.0, 1.0, float(np.max(t)), nodes, panel)
    spec = trap_spectral.spectrum(meas.omega_p, meas.p)
    return trap_spectral.yield_from_injection(spec, np.asarray(t, float), clock)


@pytest.mark.parametrize("clock", CLOCKS)
@pytest.mark.parametrize("x", [0.01, 0.05, 1.0, 5.0])
def test_first_tap_is_exact(x, clock):
    # F(0) = x ln(1 + 1/x) exactly; the quadrature of E1 is good to ~1e-13, so 1e-10 leaves
    # a margin of three decades while still catching any O(h) quadrature error.
    F = TrapModel(x).solve([0, 1], clock).F
    assert F[0] == pytest.approx(trap_forms.first_tap_yield(x), rel=1e-10)


def test_first_tap_with_friction_coefficient():
    # mu rescales the depth: x = dsigma / (mu sigma0); same 1e-10 margin as above.
    F = TrapModel(0.3, sigma0=2.0, mu=0.5).solve([0]).F[0]
    assert F == pytest.approx(0.3 * np.log1p(1.0 / 0.3), rel=1e-10)


def test_stationary_closed_form_is_the_integral():
    # F_s = 1 / int rho_rej / omega du, derived in closed form as 1/(x ln(x/(x-1)));
    # adaptive quadrature of the integral (tolerance 1e-11) must agree to 1e-8.
    for x in (1.5, 3.0, 10.0):
        def f(u, x=x):
            return trap_forms.rho_rej_paper(u) * np.exp(u / x)

        # beyond u = 600 the integrand is below exp(-200); the log singularity sits at 0
        val = sum(integrate.quad(f, a, b, epsabs=1e-14, epsrel=1e-12, limit=200)[0]
                  for a, b in ((0, 1), (1, 600)))
        assert trap_forms.stationary_yield(x) == pytest.approx(1.0 / val, rel=1e-8)


@pytest.mark.parametrize("clock", CLOCKS)
def test_relaxes_to_the_stationary_state_above_the_transition(clock):
    # x = 3: the approach to stationarity goes as t^-(x-1) = 1e-12 at t = 1e6, below the
    # quadrature error (~1e-12); 1e-8 is then a strict test of F_s and of P_s.
    x = 3.0
    sol = TrapModel(x).solve([1e6], clock)
    assert sol.F[0] == pytest.approx(trap_forms.stationary_yield(x), rel=1e-8)
    sn = np.array([0.05, 0.5, 1.0, 3.0, 8.0])
    assert sol.normal_distribution(sn, 1e6) == pytest.approx(
        trap_forms.stationary_normal(sn, x), rel=1e-8)
    st = np.linspace(0.0, 1.0, 7)
    assert sol.tangential_distribution(1.0, st, 1e6) == pytest.approx(
        trap_forms.stationary_joint(1.0, st, x), rel=1e-8)


def test_stationary_initial_state_stays_put():
    # Started from P_s (a general P0, sampled on the cone quadrature), F must stay at F_s
    # and the distribution at P_s: 1e-8 covers the cone quadrature (~1e-12 measured).
    x = 3.0
    model = TrapModel(x, p0=lambda sn, st: trap_forms.stationary_joint(sn, st, x))
    sol = model.solve([0, 1, 100, 1e4, 1e6], "taps")
    assert sol.F == pytest.approx(trap_forms.stationary_yield(x), rel=1e-8)
    sn = np.array([0.1, 1.0, 3.0])
    assert sol.normal_distribution(sn, 100) == pytest.approx(
        trap_forms.stationary_normal(sn, x), rel=1e-8)


@pytest.mark.parametrize("clock", CLOCKS)
@pytest.mark.parametrize("x", [1e-3, 0.05, 1.0, 100.0])
def test_mass_conserved_and_nothing_negative_up_to_1e9(x, clock):
    # Probability is conserved by construction (sum p = 1, exact zero mode when nothing is
    # frozen); the defect is round-off of ~200 positive terms and of the slowest rates,
    # measured <= 2e-13 up to t = 1e9 for these x, hence 1e-12.
    t = np.unique(np.round(np.logspace(0, 9, 19)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        sol = TrapModel(x).solve(t, clock)
    assert np.all(np.isfinite(sol.F)) and np.all(sol.F > 0)
    assert np.all(np.abs(sol.mass(t[::3]) - 1.0) < 1e-12)
    c = sol.not_yielded(1000, np.logspace(0, 8, 17))
    assert np.all((c >= 0) & (c <= 1)) and np.all(np.diff(c) <= 1e-15)


@pytest.mark.parametrize("clock", CLOCKS)
@pytest.mark.parametrize("x", [0.01, 0.05, 0.2, 1.0, 5.0])
def test_accuracy_1e6_from_1_to_1e6(x, clock):
    # The target: 1e-6 relative error of F over t = 1..1e6. The reference has twice
    # the nodes per panel and half the panel width (converged to ~1e-10, see the benchmark).
    sol = TrapModel(x).solve(T_DECADES, clock)
    err = np.abs(sol.F / _reference(x, T_DECADES, clock) - 1.0)
    assert err.max() < 1e-6
    # and the solver's own estimate says so
    assert sol.error_estimate.max() < 1e-6


def test_error_falls_with_nodes():
    # Gauss panels converge geometrically: each +2 nodes per panel gains ~100x (measured
    # 1.2e-4, 1.1e-6, 6.5e-9, 4.8e-11 for 4..10 nodes); require 10x per step.
    x, t = 0.05, T_DECADES
    ref = _reference(x, t, "continuous", nodes=24, panel=0.7)
    errs = [np.abs(_reference(x, t, "continuous", nodes=n, panel=2.0) / ref - 1).max()
            for n in (4, 6, 8, 10)]
    assert all(a > 10 * b for a, b in itertools.pairwise(errs))
    assert errs[2] < 1e-7  # the default (8 nodes, panel 2) meets the 1e-6 target


def test_mass_is_conserved_near_the_transition():
    # Just below x = 1 the deep traps form a cluster of rates of ~1e-17..1e-16. A dense
    # eigensolver's absolute error of ~1e-16 drifted the mass by 3e-17 per unit time there
    # (2.8e-8 at t = 1e9 for x = 0.9, 9e-8 at x = 1 on another processor); each rate solved
    # from its nearest pole leaves round-off alone (3.3e-16 the worst measured over
    # x = 1e-3..100): 1e-14, with no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", AccuracyWarning)
        for x in (0.8, 0.9, 0.99, 1.0):
            sol = TrapModel(x).solve([1, 1e9])
            assert sol.estimates["mass_defect"] < 1e-14, x


def _secular(lam: Fraction, omega, p, p0) -> Fraction:
    """G(lam) = sum p/(omega + lam) + p0/lam, exactly."""
    return sum(Fraction(pi) / (Fraction(oi) + lam) for oi, pi in zip(omega, p, strict=True)) + (
        Fraction(p0) / lam if p0 else 0)


@pytest.mark.parametrize("p0", [0.0, 1e-3])
def test_every_rate_is_bracketed_to_a_relative_1e_13_in_exact_arithmetic(p0):
    # rates from 1e-18 to 1: each nonzero rate lam of the spectrum must have the secular
    # function G change sign between lam (1 - 1e-13) and lam (1 + 1e-13), evaluated in
    # rational arithmetic: the rate is right to that relative precision, the slowest too
    rng = np.random.default_rng(7)
    omega = np.sort(10.0 ** rng.uniform(-18, 0, 12))
    p = rng.uniform(0.1, 1.0, 12)
    p *= (1.0 - p0) / p.sum()
    spec = trap_spectral.spectrum(omega, p, conserved=p0 == 0, frozen=p0)
    rates = spec.lam[spec.lam < 0]
    assert rates.size == (12 if p0 else 11) and (p0 or spec.lam[-1] == 0.0)
    for lam in rates:
        lo = _secular(Fraction(lam) * (1 - Fraction(1, 10**13)), omega, p, p0)
        hi = _secular(Fraction(lam) * (1 + Fraction(1, 10**13)), omega, p, p0)
        assert (lo > 0) != (hi > 0), lam
    # the weights are those of the eigenvectors: they sum to |s|^2 = sum p omega
    assert spec.w.sum() == pytest.approx(float(np.sum(p * omega)), rel=1e-13)


def test_spectrum_agrees_with_a_dense_eigensolver_where_that_one_is_accurate():
    # rates of order one (absolute errors of 1e-16 are then relative ones), a repeated node
    # and a node without weight: the same modes as LAPACK to 1e-12
    from scipy import linalg

    rng = np.random.default_rng(3)
    omega = np.concatenate([rng.uniform(0.05, 1.0, 20), [0.5, 0.5, 0.7]])
    p = np.concatenate([rng.uniform(0.0, 1.0, 20), [0.2, 0.1, 0.0]])
    p /= 1.1 * p.sum()
    s = np.sqrt(p * omega)
    lam, q = linalg.eigh(np.diag(-omega) + np.outer(s, s))
    spec = trap_spectral.spectrum(omega, p, frozen=1.0 - p.sum())
    np.testing.assert_allclose(spec.lam, lam, rtol=0, atol=1e-12)
    np.testing.assert_allclose(spec.w, (q.T @ s) ** 2, rtol=0, atol=1e-12)


def test_coarse_quadrature_warns_but_stays_sane():
    with pytest.warns(AccuracyWarning, match="error estimate"):
        sol = TrapModel(0.05, nodes=2).solve([1, 1e3, 1e9])
    assert np.all(np.isfinite(sol.F)) and np.all(sol.F > 0)
    assert np.all(sol.error_estimate > 1e-6)
    assert sol.mass([1e9])[0] == pytest.approx(1.0, abs=1e-12)


def test_every_quantity_carries_an_estimate_and_warns_when_coarse():
    # At the default resolution all estimates are far below 1e-6 (measured 1e-9..1e-11);
    # with 3 nodes per panel they exceed it and each quantity warns on its own.
    sn = np.linspace(0.05, 4, 9)
    sol = TrapModel(0.05).solve([1, 100])
    sol.not_yielded(100, [1, 10]), sol.tau([100]), sol.normal_distribution(sn, 100)
    assert set(sol.estimates) == {"mass_defect", "not_yielded", "tau", "normal_distribution"}
    assert max(sol.estimates.values()) < 1e-6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        coarse = TrapModel(0.05, nodes=3).solve([1, 100])
    with pytest.warns(AccuracyWarning, match="normal_distribution"):
        coarse.normal_distribution(sn, 100)
    with pytest.warns(AccuracyWarning, match="not_yielded"):
        coarse.not_yielded(100, [1, 10])


def test_clocks_are_labelled_and_differ_at_small_t():
    # Same first tap; afterwards the per-tap map depletes shallow contacts faster
    # (1 - omega < exp(-omega)), so at t = 1 the taps F is lower: a sanity check of labels.
    c = TrapModel(0.05).solve([0, 1], "continuous")
    d = TrapModel(0.05).solve([0, 1], "taps")
    assert (c.clock, d.clock) == CLOCKS
    assert c.F[0] == pytest.approx(d.F[0], rel=1e-12)
    assert d.F[1] < c.F[1]


def test_tau_tends_to_inverse_yield_frequency():
    # Continuous clock: C(t_w, t) = 1 - F(t_w) t + O(omega t^2) with omega <= 1, so at the
    # level 1 - 1e-4 F the delay is 1e-4 up to a relative 1e-4; 1e-3 is safe. C comes from
    # the populations at t_w, F from the modes: this ties the two routes together.
    sol = TrapModel(0.05).solve([10, 100, 1000])
    for tw, f in zip(sol.t, sol.F, strict=True):
        tau = sol.tau([tw], level=1 - 1e-4 * f)[0]
        assert tau == pytest.approx(1e-4, rel=1e-3)


def test_one_tap_not_yielded_is_one_minus_F():
    # Taps clock: the fraction not yielding at tap t_w + 1 is 1 - F[t_w] exactly (round-off).
    sol = TrapModel(0.05).solve([0, 10, 1000], "taps")
    for tw, f in zip(sol.t, sol.F, strict=True):
        assert sol.not_yielded(tw, [1])[0] == pytest.approx(1 - f, abs=1e-12)


def test_tau_unreachable_is_inf_with_warning():
    # For x = 0.01 more than 1/e of the contacts sit deeper than dsigma ln(1e15): they
    # cannot yield within the search range, so tau at level 1/e is reported as inf.
    sol = TrapModel(0.01).solve([1])
    with pytest.warns(AccuracyWarning, match="inf"):
        assert np.isinf(sol.tau([1], level=np.exp(-1))[0])


@pytest.mark.parametrize("clock", CLOCKS)
def test_aging_exponents_near_linear(clock):
    # The paper: time between events grows linearly. The model is Bouchaud's trap model
    # with exponent x, so 1/F ~ t^(1 - x) up to log corrections: 0.95 for x = 0.05;
    # measured 0.94-0.95 over 1e1..1e4, hence the 0.02 window.
    from taplab.analysis.trap.figures import measure_exponents

    res = measure_exponents(0.05, 1.0, clock, (10.0, 1e4), levels=(0.9,))
    assert res["inv_F"]["exponent"] == pytest.approx(0.95, abs=0.02)
    # tau probes deeper traps than 1/F does: its exponent is larger, but below 1.2
    assert res["inv_F"]["exponent"] < res["tau_0.9"]["exponent"] < 1.2


def test_result_before_solve_is_an_error():
    with pytest.raises(NotComputedError, match="solve"):
        TrapModel(0.05).last_solution  # noqa: B018


@pytest.mark.parametrize(("kwargs", "times", "field"), [
    ({"dsigma": -0.1}, [1], "dsigma"),
    ({"dsigma": 0.0}, [1], "dsigma"),
    ({"dsigma": 0.05, "sigma0": 0.0}, [1], "sigma0"),
    ({"dsigma": 0.05, "sigma0": -1.0}, [1], "sigma0"),
    ({"dsigma": 0.05}, [10, 1], "times"),
    ({"dsigma": 0.05}, [-1, 1], "times"),
    ({"dsigma": 0.05}, [1, float("nan")], "times"),
])
def test_bad_input_names_the_field(kwargs, times, field):
    with pytest.raises(InputError) as info:
        TrapModel(**kwargs).solve(times)
    assert info.value.field == field


def test_bad_clock_and_fractional_taps():
    with pytest.raises(InputError, match="clock"):
        TrapModel(0.05).solve([1], "hours")
    with pytest.raises(InputError, match="whole numbers of taps"):
        TrapModel(0.05).solve([1.5], "taps")


def test_p_rej_that_does_not_normalise_is_refused():
    with pytest.raises(InputError, match="integral 2"):
        TrapModel(0.05, p_rej=lambda sn, st: 2 * trap_forms.p_rej_paper(sn, st)).solve([1])
    with pytest.raises(InputError, match="rho_rej"):
        TrapModel.from_depth_table([0, 1, 2], [1, 0.5, 0.2], [1, 1, 1])


def test_functions_path_matches_depth_path():
    # The same paper forms given as functions go through the general cone quadrature and the
    # Lanczos reduction; agreement to 1e-8 (measured 3e-12) checks that general path.
    x = 0.2
    t = [0, 1, 10, 100, 1e4]
    ref = TrapModel(x).solve(t)
    gen = TrapModel(x, omega=lambda sn, st: trap_forms.omega_paper(sn, st, x),
                    p_rej=trap_forms.p_rej_paper).solve(t)
    assert gen.F == pytest.approx(ref.F, rel=1e-8)


def test_depth_table_exponential_model():
    # rho_rej = exp(-u), omega = exp(-u/d): F0 = d/(1 + d) and, for d > 1, F_s = 1 - 1/d.
    # The table is linear in rho between 4001 points (h = 0.01): the interpolation error
    # h^2/8 |rho''| ~ 1e-5 bounds the tolerance 1e-4.
    d = 3.0
    u = np.linspace(0, 40, 4001)
    rho = np.exp(-u)
    rho /= np.trapezoid(rho, u)
    model = TrapModel.from_depth_table(u, np.exp(-u / d), rho)
    sol = model.solve([0, 1e6])
    assert sol.F[0] == pytest.approx(d / (1 + d), rel=1e-4)
    assert sol.F[1] == pytest.approx(1 - 1 / d, rel=1e-4)
    with pytest.raises(InputError, match="normal_distribution"):
        sol.normal_distribution([1.0], 1.0)
