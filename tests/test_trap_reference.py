"""The spectral solver against a brute-force grid and a Monte Carlo of independent contacts."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from taplab.analysis.trap import forms as trap_forms
from taplab.analysis.trap import reference as trap_reference
from taplab.analysis.trap.model import TrapModel
from taplab.workflow.errors import InputError

X = 0.05  # the paper's Fig. 4 value


def test_spectral_equals_the_grid_map_on_the_same_cells():
    # Same cells, same omega, same P_rej masses: the per-tap map stepped 100 times and the
    # spectral solution (40 000 cells reduced by Gauss rules in ln omega) solve the same
    # linear problem; only round-off separates them (measured 1e-12).
    cells = trap_reference.grid_cells(X, n_sigma_n=100, n_q=100)
    t = np.arange(0, 101, 10)
    brute = trap_reference.brute_force(cells, t, "taps")
    model = TrapModel.from_points(cells.area, cells.omega, cells.p_mass / cells.area)
    assert model.solve(t, "taps").F == pytest.approx(brute, rel=1e-9)


def test_general_initial_state_on_the_same_cells():
    # P0 concentrated on the weak contacts (sigma_n < 0.5): the general-initial-state path
    # of the solver against the stepped map on the same cells, again round-off apart.
    cells = trap_reference.grid_cells(X, n_sigma_n=60, n_q=60)
    m0 = np.where(cells.sigma_n < 0.5, cells.p_mass, 0.0)
    m0 /= m0.sum()
    t = np.arange(0, 101, 10)
    brute = trap_reference.brute_force(cells, t, "taps", m0=m0)
    model = TrapModel.from_points(cells.area, cells.omega, cells.p_mass / cells.area,
                                  m0 / cells.area)
    sol = model.solve(t, "taps")
    assert sol.F == pytest.approx(brute, rel=1e-9)
    # the populations behind not_yielded conserve the mass too (cells with equal omega must
    # be merged for the partial fractions to stay finite)
    assert sol.mass(t) == pytest.approx(1.0, abs=1e-12)


def test_grid_converges_to_the_depth_solution_at_second_order():
    # Midpoint cells: error ~ h^2, so halving h must divide it by ~4 (at least 3).
    t = np.arange(0, 51, 5)
    exact = TrapModel(X).solve(t, "taps").F
    errs = []
    for n in (50, 100):
        cells = trap_reference.grid_cells(X, n_sigma_n=n, n_q=2 * n)
        errs.append(np.abs(trap_reference.brute_force(cells, t, "taps") / exact - 1).max())
    assert errs[1] < errs[0] / 3
    assert errs[1] < 0.05


def test_explicit_euler_converges_at_first_order():
    # Continuous clock on fixed cells: Euler's error ~ dt; halving dt halves it (within
    # 20 %, the O(dt^2) remainder at dt = 0.5).
    cells = trap_reference.grid_cells(X, n_sigma_n=40, n_q=80)
    exact = TrapModel.from_points(cells.area, cells.omega, cells.p_mass / cells.area)
    t = np.array([1.0, 5.0, 20.0])
    ref = exact.solve(t).F
    e1 = np.abs(trap_reference.brute_force(cells, t, "continuous", dt=0.5) / ref - 1).max()
    e2 = np.abs(trap_reference.brute_force(cells, t, "continuous", dt=0.25) / ref - 1).max()
    assert e1 / e2 == pytest.approx(2.0, rel=0.2)


def test_euler_step_beyond_one_is_refused():
    cells = trap_reference.grid_cells(X, n_sigma_n=4, n_q=4)
    with pytest.raises(InputError, match="dt"):
        trap_reference.brute_force(cells, [2.0], "continuous", dt=2.0)


def test_monte_carlo_taps():
    # 1e5 independent contacts: the yield count of a tap is a sum of independent Bernoulli
    # draws, variance <= N F (1 - F). 4.5 sigma over 150 taps: false alarm below 1e-3.
    n, taps = 100_000, 150
    mc = trap_reference.monte_carlo_taps(X, taps, n, seed=1)
    F = TrapModel(X).solve(np.arange(taps), "taps").F
    z = (mc - F) / np.sqrt(F * (1 - F) / n)
    assert np.abs(z).max() < 4.5
    # and the scatter is the expected one: mean z^2 within 4 sigma of 1 (sd sqrt(2/150))
    assert np.mean(z**2) == pytest.approx(1.0, abs=4 * np.sqrt(2 / taps))


def test_monte_carlo_not_yielded():
    # Fraction with no yield during taps t_w+1..t_w+k: binomial, 4.5 sigma.
    n, tw, t = 100_000, 20, 80
    mc = trap_reference.monte_carlo_not_yielded(X, tw, t, n, seed=2)
    c = TrapModel(X).solve([tw], "taps").not_yielded(tw, np.arange(t + 1))
    sd = np.sqrt(np.maximum(c * (1 - c), 1e-12) / n)
    assert np.abs((mc - c) / sd).max() < 4.5


def test_monte_carlo_continuous_time():
    # Exact exponential waiting times; yields per contact per bin against the integral of
    # F over the bin (20-point Gauss). The batch standard error is itself uncertain by
    # ~16 % (20 batches), so 4.5 of them over 8 bins.
    edges = np.array([0, 0.5, 1, 2, 5, 10, 20, 50, 100.0])
    mean, err = trap_reference.monte_carlo_continuous(X, edges, 200_000, seed=3)
    sol = TrapModel(X).solve([0, 100])
    g, w = np.polynomial.legendre.leggauss(20)
    expect = np.array([(b - a) / 2 * w @ sol.F_at(a + (b - a) * (g + 1) / 2)
                       for a, b in itertools.pairwise(edges)])
    assert np.abs((mean - expect) / err).max() < 4.5


def test_monte_carlo_from_another_initial_state():
    # A general P0 (the rejuvenated form with twice the mean force) goes through the
    # general-initial-state path of the solver, for F and for the populations behind the
    # not-yielded fraction; same binomial 4.5-sigma criterion as above.
    n, taps, tw = 100_000, 60, 10

    def p0(sn, st):
        return trap_forms.p_rej_paper(sn, st, sigma0=2.0)

    sol = TrapModel(X, p0=p0).solve(np.arange(taps), "taps")
    mc = trap_reference.monte_carlo_taps(X, taps, n, seed=5, sigma0_initial=2.0)
    assert np.abs((mc - sol.F) / np.sqrt(sol.F * (1 - sol.F) / n)).max() < 4.5
    c = sol.not_yielded(tw, np.arange(41))
    mc_c = trap_reference.monte_carlo_not_yielded(X, tw, 40, n, seed=6, sigma0_initial=2.0)
    sd = np.sqrt(np.maximum(c * (1 - c), 1e-12) / n)
    assert np.abs((mc_c - c) / sd).max() < 4.5
