"""Certified cases of the synthetic DWS: slab limits, decorrelation scale, affine removal."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from taplab.analysis import dws
from taplab.workflow.errors import InputError


def _pack(n: int = 800, seed: int = 1, box=(4e-4, 2e-4, 9e-4)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.random((n, 3)) * np.asarray(box)


def test_slab_formula_is_one_at_zero_and_decreasing():
    X = np.concatenate([[0.0], np.logspace(-12, 1, 200)])
    g1 = dws.g1_slab(X)
    assert g1[0] == 1.0
    # Small X: g1 = 1 - c X with c = O(L^2); at X = 1e-12 the deviation is ~1e-10, so
    # 1e-9 bounds it with room while still detecting an O(1) error in the prefactor.
    assert abs(g1[1] - 1.0) < 1e-9
    assert np.all(np.diff(g1) < 0)
    assert np.all((g1 > 0) & (g1 <= 1))


def test_slab_formula_linear_term_matches_diffusion_theory():
    # Thick slabs: g1 -> y/sinh(y) = 1 - y^2/6 with y^2 = (L/l*)^2 X, i.e. the mean path
    # of ~L^2 transport lengths, each costing X/3 of phase variance.
    optics = dws.Optics(L_over_lstar=400.0)
    X = 1e-10
    slope = (1.0 - dws.g1_slab(X, optics)) / X
    # Leading term L^2/6 with corrections of relative order ze/L and z0/L (~0.5 %); 2 % covers
    # them and the finite-X curvature (X L^2 = 1.6e-5).
    assert slope == pytest.approx(400.0**2 / 6.0, rel=0.02)


def test_thick_slab_tends_to_y_over_sinh_y():
    # For L >> 1, g1 -> y / sinh(y) with y = L sqrt(X) (the point-source-free limit). The
    # corrections are O(1/L): 1 % at L = 400 for y up to 2.
    optics = dws.Optics(L_over_lstar=400.0)
    y = np.linspace(0.05, 2.0, 20)
    X = (y / 400.0) ** 2
    assert dws.g1_slab(X, optics) == pytest.approx(y / np.sinh(y), rel=0.01)


def test_large_X_does_not_overflow():
    g = dws.intensity_correlation([1e2, 1e6, 1e12])
    assert np.all(np.isfinite(g)) and np.all(g >= 0) and g[0] < 1e-50


@pytest.mark.parametrize(("L", "lo_nm", "hi_nm"), [(20.0, 6.0, 7.0), (10.0, 12.0, 13.0)])
def test_decorrelation_scale_matches_known_values(L, lo_nm, hi_nm):
    # He-Ne in water: g = 1/e at an rms relative displacement of ~6-12 nm for L/l* = 20-10
    # (the physics notes). The 1 nm windows are the rounding of those quoted values.
    rms = dws.decorrelation_rms(optics=dws.Optics(L_over_lstar=L))
    assert lo_nm * 1e-9 < rms < hi_nm * 1e-9


def test_decorrelation_scale_goes_as_lstar_over_L():
    # y/sinh(y) limit: the decorrelation displacement is inversely proportional to L/l*;
    # between L = 100 and 200 the O(1/L) corrections change the ratio by < 2 %.
    r1 = dws.decorrelation_rms(optics=dws.Optics(L_over_lstar=100.0))
    r2 = dws.decorrelation_rms(optics=dws.Optics(L_over_lstar=200.0))
    assert r1 / r2 == pytest.approx(2.0, rel=0.02)


def test_k0_for_hene_in_water():
    # 2 pi 1.33 / 632.8 nm = 1.3206e7 1/m (physics notes: 1.32e7).
    assert dws.Optics().k0 == pytest.approx(1.3206e7, rel=1e-4)


def test_pure_rigid_plus_affine_motion_gives_g_one():
    x0 = _pack()
    rot = Rotation.from_rotvec([2e-3, -1e-3, 3e-3]).as_matrix()
    strain = np.array([[1e-4, 2e-5, 0.0], [0.0, -3e-5, 1e-5], [4e-6, 0.0, 2e-4]])
    shift = np.array([3e-7, -2e-7, 5e-8])
    x1 = x0 @ (rot @ (np.eye(3) + strain)).T + shift
    res = dws.msdws(x0, x1)
    # Residuals are round-off of positions ~1e-3 m: |dr| <~ 1e-18 m, X ~ k0^2 1e-36 ~ 1e-22,
    # so g differs from 1 by ~1e-20, far below double precision of 1.
    assert res.msd < 1e-30
    assert res.g == 1.0 or abs(res.g - 1.0) < 1e-14
    assert np.allclose(res.fit.a + res.fit.B @ (0 - res.fit.center), shift, atol=1e-12)


def test_periodic_wrap_is_unwrapped():
    box = (4e-4, 2e-4, 9e-4)
    x0 = _pack(box=box)
    shift = np.array([7e-6, 0.0, 0.0])
    x1 = x0 + shift
    x1[:, 0] %= box[0]  # dump positions are wrapped into the box
    res = dws.msdws(x0, x1, period=box[0])
    # Without unwrapping, the particles that crossed x = Lx would show a 0.4 mm jump.
    assert res.g == pytest.approx(1.0, abs=1e-12)
    assert res.fit.a[0] == pytest.approx(7e-6, rel=1e-9)


def test_random_displacements_give_expected_X():
    x0 = _pack(n=20000, seed=3)
    rng = np.random.default_rng(4)
    sigma = 3e-9  # per-component rms [m]
    x1 = x0 + rng.normal(0, sigma, x0.shape)
    optics = dws.Optics()
    res = dws.msdws(x0, x1, optics)
    expected = optics.k0**2 * 3 * sigma**2
    # The standard error of <dr^2> over 20000 particles is sqrt(2/3)/sqrt(20000) = 0.6 %;
    # 3 % is 5 sigma, and the 12 removed affine coefficients bias it by 0.06 % only.
    assert res.X == pytest.approx(expected, rel=0.03)
    assert res.X_err == pytest.approx(expected * np.sqrt(2 / 3 / 20000), rel=0.1)
    # Small displacements: the sinc phase factor agrees with the Gaussian variable; the
    # difference is O(X^2) relative (k0 rms ~ 0.07), below 1 %.
    Xs, _ = dws.decorrelation_variable(x1 - x0, optics, method="sinc")
    assert Xs == pytest.approx(res.X, rel=0.01)


def test_sinc_method_saturates_for_large_movers():
    # One bead in ten moves a micron, the rest stay: the Gaussian X is dominated by it,
    # the sinc one tends to -3 ln(0.9) (those beads' scattering is fully decorrelated).
    dr = np.zeros((1000, 3))
    dr[::10, 0] = 1e-6
    X_g, _ = dws.decorrelation_variable(dr, method="gaussian")
    X_s, _ = dws.decorrelation_variable(dr, method="sinc")
    k0 = dws.Optics().k0
    assert X_g == pytest.approx(0.1 * (k0 * 1e-6) ** 2, rel=1e-12)
    # sinc^2(k0 * 1 um) ~ 1/(13.2)^2 sin^2 ~ 4e-3 at most: X_s within 0.5 % of the limit.
    assert X_s == pytest.approx(-3 * np.log(0.9), rel=5e-3)


def test_probe_volume_at_one_third_and_away_from_walls():
    rng = np.random.default_rng(5)
    n = 30000
    box = np.array([5e-4, 3e-4, 1.5e-3])
    p = rng.random((n, 3)) * box
    r = np.full(n, 22.5e-6)
    probe = dws.ProbeVolume()
    m = probe.select(p, r, periodic=(True, False))
    z = p[m, 2]
    b = probe.bounds(p, r)
    # Centre at 1/3 of the pile height from the bottom; with 30000 uniform points the slab
    # mean is within ~1 % of its centre.
    h = b["top"] - b["bottom"]
    assert np.mean(z) == pytest.approx(b["bottom"] + h / 3, rel=0.01)
    assert np.ptp(z) <= 6 * 45e-6 + 1e-12
    # y is walled: no selected centre within 2 d of the pack's extent; x periodic: all kept.
    assert p[m, 1].min() >= p[:, 1].min() - 22.5e-6 + 2 * 45e-6 - 1e-12
    assert p[m, 0].min() < 0.02 * box[0]


def test_bad_optics_are_rejected_with_field_names():
    with pytest.raises(InputError, match="L_over_lstar"):
        dws.Optics(L_over_lstar=0.5)
    with pytest.raises(InputError, match="wavelength"):
        dws.Optics(wavelength=-1.0)
    with pytest.raises(InputError, match="method"):
        dws.decorrelation_variable(np.zeros((3, 3)), method="nope")


def test_displacement_scale_multiplies_the_relative_displacements():
    s = 0.3  # a user's factor (taplab fit --displacement-scale)
    x0 = _pack(n=500, seed=8)
    x1 = x0 + np.random.default_rng(9).normal(0, 1e-7, x0.shape)
    raw = dws.msdws(x0, x1)
    scaled = dws.msdws(x0, x1, displacement_scale=s)
    # msd is quadratic in the displacements: exact up to round-off.
    assert scaled.msd == pytest.approx(raw.msd * s * s, rel=1e-10)
    assert scaled.g > raw.g
    with pytest.raises(InputError, match="displacement_scale"):
        dws.msdws(x0, x1, displacement_scale=0.0)
