"""Campaign statistics on answers the tests build themselves."""

from __future__ import annotations

import math

import numpy as np
import pytest
from taplab.analysis import campaign_stats as cs
from taplab.analysis.aging import interpolate_tau


def test_paired_differences_and_their_sem():
    base = {1: 1.0, 2: 1.2, 3: 0.9, 4: None}
    knob = {1: 1.1, 2: 1.5, 3: 0.8, 4: 1.0, 5: 2.0}
    d = cs.paired(knob, base)
    diffs = [0.1, 0.3, -0.1]
    assert d["n"] == 3
    assert d["mean"] == pytest.approx(np.mean(diffs), abs=1e-15)
    assert d["sem"] == pytest.approx(np.std(diffs, ddof=1) / math.sqrt(3), abs=1e-15)
    assert d["per_pack"][4] is None and 5 not in d["per_pack"]
    # Student-t over 3 pairs: t(0.975, 2) = 4.3027 (tables), half-width 4.3027 * 0.2 / sqrt 3
    half = 4.302653 * 0.2 / math.sqrt(3)
    assert d["ci95"] == pytest.approx([0.1 - half, 0.1 + half], abs=1e-6)
    assert d["resolved"] is False  # [-0.40, 0.60] holds 0


def test_an_effect_is_resolved_only_when_its_t_interval_excludes_zero():
    base = {1: 0.0, 2: 0.0, 3: 0.0}
    assert cs.paired({1: 1.0, 2: 1.1, 3: 0.9}, base)["resolved"] is True
    assert cs.paired({1: -1.0, 2: -1.1, 3: -0.9}, base)["resolved"] is True
    # mean 0.3, sem 0.1: excluded at 1.96 sem (a normal interval), not at 4.30 (Student, n=3)
    h = 0.1 * math.sqrt(3)  # the std of (0.3 - h, 0.3, 0.3 + h), so the sem is 0.1
    d = cs.paired({1: 0.3 - h, 2: 0.3, 3: 0.3 + h}, base)
    assert d["sem"] == pytest.approx(0.1, abs=1e-12)
    assert d["resolved"] is False
    one = cs.paired({1: 5.0}, {1: 0.0})
    assert (one["ci95"], one["resolved"]) == (None, None)


def test_late_mean_and_log_interpolation():
    assert cs.mean_after([0, 10, 50, 60], [9, 9, 1.0, 2.0], 50) == 1.5
    assert cs.mean_after([0, 10], [1, 2], 50) is None
    # tau = 3 t_w^1.2 is exact under log-log interpolation
    t = np.array([4.0, 16.0, 64.0])
    assert interpolate_tau(t, 3 * t**1.2, 10.0) == pytest.approx(3 * 10**1.2, rel=1e-12)
    assert interpolate_tau(t, 3 * t**1.2, 100.0) is None


def _window_mean(tw, F, at, width=2**0.5):
    # the test's own log-window mean, the smoothing the law is fitted through
    return np.array([np.mean([f for t, f in zip(tw, F, strict=True)
                              if a / width <= t <= a * width]) for a in at])


@pytest.mark.parametrize("gamma", [1.0, 0.6, 2.5])
def test_the_pooled_exponent_comes_back_exactly_with_a_prefactor_per_pack(gamma):
    rng = np.random.default_rng(3)
    packs = []
    for C in (2.0, 9.0, 40.0):  # packs whose tau differ by their prefactor only
        F_tw = np.arange(0, 200, dtype=float)
        F = 0.4 * (1 + F_tw) ** -0.3 * (1 + 0.05 * rng.standard_normal(F_tw.size))
        tw = np.array([1.0, 3, 9, 27, 81])
        tau = C * _window_mean(F_tw, F, tw) ** -gamma
        packs.append((tw, tau, 0.1 * tau, F_tw, F))
    fit = cs.tau_vs_F_pooled(packs)
    assert fit.gamma == pytest.approx(gamma, rel=1e-9)
    assert fit.n_packs == 3 and fit.n_points == 15
    assert fit.reduced_chi2 == pytest.approx(0.0, abs=1e-12)
    d = fit.as_dict()
    assert d["holds"] is (gamma == 1.0)


def test_no_exponent_without_a_lever_arm_or_points():
    one = (np.array([1.0, 2.0]), np.array([1.0, 2.0]), np.array([0.1, 0.2]),
           np.arange(5.0), np.full(5, 0.2))
    assert cs.tau_vs_F_pooled([]).gamma is None
    fit = cs.tau_vs_F_pooled([one])
    assert fit.gamma is None and "too few" in fit.message


def test_the_pack_to_pack_interval_covers_an_exponent_that_differs_between_packs():
    """Packs whose own exponents scatter about 1 (sd 0.3), each measured with a small error:
    the Student-t interval over packs covers 1 in ~95 % of campaigns, the pooled fit's
    interval (within-pack scatter only) far less often. 400 campaigns of 3 packs: the
    binomial sd of a 95 % coverage is 1.1 %, so [0.91, 0.99] is 3.6 sd on each side."""
    rng = np.random.default_rng(11)
    F_tw = np.arange(0, 200, dtype=float)
    tw = np.array([1.0, 3, 9, 27, 81])
    hit_packs = hit_pooled = 0
    trials = 400
    for _ in range(trials):
        packs = []
        for _ in range(3):
            gamma = 1.0 + 0.3 * rng.standard_normal()
            F = 0.4 * (1 + F_tw) ** -0.5
            Fs = _window_mean(F_tw, F, tw)
            tau = 5.0 * Fs**-gamma * np.exp(0.02 * rng.standard_normal(tw.size))
            packs.append((tw, tau, 0.02 * tau, F_tw, F))
        d = cs.tau_vs_F_pooled(packs).as_dict()
        lo, hi = d["gamma_packs_ci95"]
        hit_packs += lo <= 1.0 <= hi
        lo, hi = d["gamma_ci95"]
        hit_pooled += lo <= 1.0 <= hi
    assert 0.91 <= hit_packs / trials <= 0.99
    assert hit_pooled / trials < 0.6
