"""Fitting the trap model to yield curves whose parameters are known."""

from __future__ import annotations

import numpy as np
import pytest
from taplab.analysis.trap.fit import fit_yield_curve, model_curve
from taplab.workflow.errors import InputError


def test_recovers_x_from_binomial_data_within_its_error():
    # 5e4 contacts per tap observed for 300 taps at x = 0.07: the fit must land within 3
    # standard errors and chi2/dof near 1 (dof = 299: sd of chi2/dof is 0.08, window 0.3).
    rng = np.random.default_rng(4)
    n, x = 50_000, 0.07
    t = np.arange(300.0)
    F = model_curve(x, t, "taps")
    obs = rng.binomial(n, F) / n
    fit = fit_yield_curve(t, obs, np.sqrt(F * (1 - F) / n), clock="taps")
    assert fit.success and fit.clock == "taps"
    assert abs(fit.x - x) < 3 * fit.x_err
    assert fit.chi2_dof == pytest.approx(1.0, abs=0.3)


def test_recovers_x_and_time_scale_from_exact_data():
    # Noise-free data: both parameters to 1e-5 (the curve itself is accurate to ~1e-8).
    t = np.logspace(0, 4, 30)
    obs = model_curve(0.1, t, "continuous", t0=2.5)
    fit = fit_yield_curve(t, obs, clock="continuous", fit_timescale=True)
    assert fit.x == pytest.approx(0.1, rel=1e-5)
    assert fit.t0 == pytest.approx(2.5, rel=1e-5)
    assert fit.chi2 < 1e-12


def test_zero_yield_taps_are_data_when_errors_are_given():
    # Small samples see taps without yields; with errors they enter the chi-square.
    t = np.arange(50.0)
    F = model_curve(0.05, t, "taps")
    obs = np.where(t % 10 == 9, 0.0, F)
    fit = fit_yield_curve(t, obs, np.full(t.size, 1e-3), clock="taps")
    assert fit.success and 0.03 < fit.x < 0.07


@pytest.mark.parametrize(("t", "F"), [([0, 1], [0.1, 0.0]), ([1, 0], [0.1, 0.1]),
                                      ([0, 1], [0.1])])
def test_bad_data_is_refused(t, F):
    with pytest.raises(InputError):
        fit_yield_curve(t, F)
