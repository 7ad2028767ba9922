"""Known answers built by hand in the test: the tau of a stretched exponential, and a slide.

Every expected value here is written out by the test from the physics, not computed by the
code under test: g(t) is ``exp(-(t/tau)^alpha)`` evaluated with numpy here (not by
:func:`taplab.analysis.fits.stretched_exponential`, the fits' own model), and the Coulomb
range of a contact, ``mu |F_n| / k_t``, is Hertz-Mindlin's as LIGGGHTS' ``hertz/history``
model has it (k_t = 8 G* sqrt(R* delta), G* = E / (4 (2 - nu)(1 + nu)) for two beads of one
material), not :func:`taplab.analysis.slip_fit.spring_range`. A defect that scales the fits'
time axis or the Coulomb range by a few per cent fails these tests; one shared by the data
and the fit (a synthetic run built with the fits' own model) would not.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from taplab.analysis import aging, dws, fits
from taplab.analysis.contacts import Material
from taplab.analysis.yields import ContactState, detect_yields

# ------------------------------------------------------------------- tau of g(t_w, t)

#: A tolerance far below the 5 % that a wrong time axis would give, and far above what
#: separates a noise-free fit from its answer: with g exact, only the optimiser's stopping
#: rule (seen ~1e-8 relative) and round-off remain.
EXACT_REL = 1e-4


def g_built_here(t: np.ndarray, tau: float, alpha: float) -> np.ndarray:
    """The paper's Eq. 2 written out here, independent of the fits' model function."""
    return np.exp(-((np.asarray(t, float) / tau) ** alpha))


@pytest.mark.parametrize(("tau", "alpha"), [(23.0, 0.8), (4.2, 0.6), (310.0, 1.0)])
def test_stretched_exponential_fit_returns_the_tau_and_alpha_g_was_built_with(
        tau: float, alpha: float) -> None:
    """Lags 1 ... 10^3.5 taps on a log grid (as kept states are), g from tau and alpha."""
    t = np.unique(np.round(np.logspace(0, 3.5, 30)))
    r = fits.fit_stretched_exponential(t, g_built_here(t, tau, alpha))
    assert r.success, r.message
    assert r["tau"] == pytest.approx(tau, rel=EXACT_REL)
    assert r["alpha"] == pytest.approx(alpha, rel=EXACT_REL)


def test_stretched_exponential_fit_of_noisy_g_is_unbiased_to_well_below_5_percent() -> None:
    """200 realisations of g with a sampling error of 0.01 (the synthetic speckle's for a
    probe of a few hundred beads): each tau scatters by 1.2 % rms (its fitted standard error
    says 1.3 %), their mean by 1.2 % / sqrt(200) = 0.08 %, and the fit's bias at this noise is
    below that (seen: under 0.16 % on five other seeds). 0.5 % on the mean is 6 standard
    errors of it and a tenth of the 5 % a wrong time axis would give."""
    rng = np.random.default_rng(20261218)
    tau, alpha, noise = 40.0, 0.8, 0.01
    t = np.unique(np.round(np.logspace(0, 3, 25)))
    clean = g_built_here(t, tau, alpha)
    taus = []
    for _ in range(200):
        r = fits.fit_stretched_exponential(t, clean + rng.normal(0.0, noise, t.size),
                                           np.full(t.size, noise), sigma_floor=0.0)
        assert r.success, r.message
        taus.append(r["tau"])
    assert np.mean(taus) == pytest.approx(tau, rel=5e-3)


def test_fit_aging_publishes_the_tau_of_every_t_w_that_g_was_built_with() -> None:
    """g(t_w, t) over every pair of a log schedule of kept states, tau(t_w) = A t_w^beta
    (tau(0) = A), exact: the per-t_w tau (fit.json's ``tau``), beta and alpha come back to
    EXACT_REL, A included (a wrong time axis scales every tau and A, not beta)."""
    A, beta, alpha = 6.0, 1.2, 0.8
    kept = np.unique(np.round(np.logspace(0, 3, 16))).astype(int)
    kept = np.concatenate([[0], kept])
    pairs = [(a, b - a) for i, a in enumerate(kept) for b in kept[i + 1:]]
    tw = np.array([p[0] for p in pairs])
    lag = np.array([p[1] for p in pairs])
    tau_of = {int(w): A * max(int(w), 1) ** beta if w > 0 else A for w in kept}
    g = g_built_here(lag, np.array([tau_of[int(w)] for w in tw]), alpha)
    z = np.zeros(g.size)
    res = aging.AgingResult("gentle", dws.Optics(), dws.ProbeVolume(), "gaussian", tw, lag, g,
                            z, z, z, z.astype(int), None)
    aging.fit_aging(res)
    tab = res.tau_table()
    assert len(tab["t_w"]) >= 8  # the t_w whose g decays within their lags
    for w, tau in zip(tab["t_w"], tab["tau"], strict=True):
        assert tau == pytest.approx(tau_of[w], rel=EXACT_REL), w
    assert res.power_law is not None
    assert res.power_law["beta"] == pytest.approx(beta, rel=EXACT_REL)
    assert math.exp(res.power_law["ln_A"]) == pytest.approx(A, rel=EXACT_REL)
    assert res.alpha["value"] == pytest.approx(alpha, rel=EXACT_REL)


# ------------------------------------------------------------------- the slide threshold

E, NU, MU = 1e8, 0.25, 0.5  # the probe's modulus of the shipped protocols, glass's nu and mu
R = 22.5e-6  # bead radius, m (45 um beads)
DELTA = 1e-9  # overlap of every contact, m: a light load, F_n ~ 8 nN
#: The slide threshold in units of the contact's Coulomb range, as documented in
#: analysis/yields.py (1 % of the spring's elastic range), and the two spring changes tried
#: on either side of it: 3 % margins, so that a Coulomb range 5 % too long or too short
#: flips one of the two verdicts.
THRESHOLD = 1e-2
ABOVE, BELOW = 1.03, 0.97


def coulomb_range(r_eff: float, delta: float) -> tuple[float, float]:
    """(|F_n|, mu |F_n| / k_t) of a Hertz-Mindlin contact, written out from the model."""
    y_star = E / (2.0 * (1.0 - NU ** 2))
    g_star = E / (4.0 * (2.0 - NU) * (1.0 + NU))
    fn = 4.0 / 3.0 * y_star * math.sqrt(r_eff) * delta ** 1.5
    kt = 8.0 * g_star * math.sqrt(r_eff * delta)
    return fn, MU * fn / kt


def ring_states(fraction: float) -> tuple[ContactState, ContactState, float]:
    """Four beads in a column closed on itself by a period along z, at rest in both states.

    Contacts (1,2), (2,3), (3,4) and, across the period, (1,4). Between the two states the
    beads do not move and the tangential springs change along x by (+s, -s, +s, +s) in that
    order (each in its pair's listed orientation, smaller id first), s = ``fraction`` x
    THRESHOLD x the Coulomb range. No rotation of the beads produces that pattern: a turn of
    bead k about y shifts its two contacts by r theta along x with signs that cancel against
    (+s, -s, +s, +s) (the pattern is orthogonal to every rolling mode of the ring), so the
    best-fitting rotations are zero and each contact's unexplained change, its slip, is s
    itself. (A single contact's change would partly be absorbed by the rotations the fit
    gives its beads; tests/test_yields.py shows by how much.)
    """
    gap = 2 * R - DELTA
    pos = np.array([[1e-4, 1e-4, 1e-4 + k * gap] for k in range(4)])
    rad = np.full(4, R)
    period = np.array([np.inf, np.inf, 4 * gap])
    fn, rng_c = coulomb_range(R / 2, DELTA)
    s = fraction * THRESHOLD * rng_c
    ids_i, ids_j = np.array([1, 2, 3, 1]), np.array([2, 3, 4, 4])
    normal = np.array([[0, 0, 1], [0, 0, 1], [0, 0, 1], [0, 0, -1]], float)  # from i to j
    # a spring loaded to 0.4 of its range along y before (any value below the limit)
    before_hist = np.tile([0.0, 0.4 * rng_c, 0.0], (4, 1))
    change = np.array([[s, 0, 0], [-s, 0, 0], [s, 0, 0], [s, 0, 0]])

    def cols(hist: np.ndarray) -> dict[str, np.ndarray]:
        return {"id_i": ids_i, "id_j": ids_j, "force_normal": -fn * normal,
                "history": hist, "overlap": np.full(4, DELTA)}

    before = ContactState(np.arange(1, 5), pos, rad, cols(before_hist), None, period=period)
    after = ContactState(np.arange(1, 5), pos, rad, cols(before_hist + change), None,
                         period=period)
    return before, after, s


def sandwich_states(fraction: float) -> tuple[ContactState, ContactState, float]:
    """One bead between a floor and a lid, at rest; both wall springs change by +s along x.

    A turn of the bead about y shifts its floor and lid contact points by -r theta and
    +r theta along x: against equal changes the best rotation is zero, and each wall
    contact's slip is s. The wall counts as a body of the beads' material with R* = r.
    """
    pos = np.array([[1e-4, 1e-4, 1e-4]])
    fn, rng_c = coulomb_range(R, DELTA)
    s = fraction * THRESHOLD * rng_c
    normal = np.array([[0, 0, -1], [0, 0, 1]], float)  # bead centre to contact point
    before_hist = np.tile([0.0, 0.4 * rng_c, 0.0], (2, 1))
    change = np.array([[s, 0, 0], [s, 0, 0]])
    no_pairs = {"id_i": np.zeros(0, np.int64), "id_j": np.zeros(0, np.int64),
                "force_normal": np.zeros((0, 3)), "history": np.zeros((0, 3)),
                "overlap": np.zeros(0)}

    def walls(hist: np.ndarray) -> dict[str, np.ndarray]:
        return {"id_particle": np.array([1, 1]), "id_mesh": np.array([0, 1]),
                "id_triangle": np.array([0, 0]), "pos_contact": pos + (R - DELTA) * normal,
                "force_normal": -fn * normal, "history": hist, "overlap": np.full(2, DELTA)}

    period = np.array([np.inf, np.inf, np.inf])
    before = ContactState(np.array([1]), pos, np.array([R]), no_pairs, walls(before_hist),
                          period=period)
    after = ContactState(np.array([1]), pos, np.array([R]), no_pairs,
                         walls(before_hist + change), period=period)
    return before, after, s


@pytest.mark.parametrize("build", [ring_states, sandwich_states], ids=["pairs", "walls"])
@pytest.mark.parametrize(("fraction", "slid"), [(ABOVE, True), (BELOW, False)],
                         ids=["above", "below"])
def test_a_spring_change_just_past_the_slide_threshold_slid_and_one_just_short_did_not(
        build, fraction: float, slid: bool) -> None:
    """The verdict on contacts whose unexplained spring change is 1.03 and 0.97 of the
    threshold, 1 % of mu |F_n| / k_t. The slip itself is checked to 1e-6 of it: round-off on
    springs of ~1e-10 m changing by ~1e-12 m is ~1e-14 relative, and the fitted rotations
    are zero up to the solver's ridge (1e-12 of the diagonal, acting on a zero right-hand
    side)."""
    before, after, s = build(fraction)
    ev = detect_yields(before, after, Material(E, NU, MU))
    assert ev.tolerance == THRESHOLD  # the default is the documented threshold
    assert not ev.lost.any() and not ev.created.any()
    assert ev.slid_before.tolist() == [slid] * ev.n_before
    assert ev.slid.tolist() == [slid] * ev.n_after
    assert ev.yield_fraction == (1.0 if slid else 0.0)
    assert ev.max_rotation * R < 1e-6 * s  # no rotation explains any of the change
    assert ev.slip == pytest.approx(np.full(ev.n_before, fraction * THRESHOLD), rel=1e-6)
    assert ev.slip_m == pytest.approx(np.full(ev.n_before, s), rel=1e-6)
