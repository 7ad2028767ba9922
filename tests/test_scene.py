"""Derived numbers of the scene against the reference values in shared/notes/physics.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from taplab.workflow.scene import G0, Beads, Fluid, Scene, Vibration


def test_reduced_gravity_and_stokes_drag_of_a_wet_45um_glass_bead():
    b, f = Beads(), Fluid()
    # notes: g' = 5.89 m/s^2, 3 pi eta d = 4.24e-7 N s/m, m = 1.19e-10 kg, tau = 0.28 ms,
    # settling 1.7 mm/s; quoted to 3 digits, so 0.5% relative tolerance.
    assert f.reduced_gravity(b) == pytest.approx(5.89, rel=5e-3)
    assert f.drag_coefficient(b.diameter_m) == pytest.approx(4.24e-7, rel=5e-3)
    assert b.mass_kg == pytest.approx(1.19e-10, rel=5e-3)
    assert b.mass_kg / f.drag_coefficient(b.diameter_m) == pytest.approx(0.28e-3, rel=2e-2)
    d = Scene().derived()
    assert d["settling_speed_m_s"] == pytest.approx(1.7e-3, rel=3e-2)  # quoted to 2 digits


def test_dry_fluid_has_full_gravity_and_no_drag():
    assert Fluid(kind="dry").reduced_gravity(Beads()) == G0
    assert Fluid(kind="dry").drag_coefficient(45e-6) == 0.0


@pytest.mark.parametrize(("modulus", "expected", "rel"), [
    # "about 23 ns": the notes' other three values scale as E^-1/2 to 24 ns, hence 6%
    (63e9, 23e-9, 6e-2),
    # two-digit quotes: 3%
    (1e9, 0.19e-6, 3e-2), (1e8, 0.61e-6, 3e-2), (1e7, 1.9e-6, 3e-2)])
def test_rayleigh_time_matches_the_notes(modulus, expected, rel):
    # the notes quote the 45 um bead; our step uses the smallest size class, so compare the
    # monodisperse value
    b = Beads(diameter_std_m=0.0, size_classes=1, poisson_ratio=0.25)
    assert b.rayleigh_time_s(modulus) == pytest.approx(expected, rel=rel)


def test_size_classes_are_normalised_and_centred():
    d, w = Beads().classes()
    assert w.sum() == pytest.approx(1.0, abs=1e-15)
    assert float((d * w).sum()) == pytest.approx(45e-6, rel=1e-12)
    # a Gaussian of std 2 um sampled on +-2 std: discrete std is within 15% of 2 um
    std = math.sqrt(float((w * (d - 45e-6) ** 2).sum()))
    assert std == pytest.approx(2e-6, rel=0.15)


def test_sine_peak_acceleration_is_a_omega_squared():
    # notes: 0.20 g at 50 nm and 1.21 g at 300 nm for a 1 kHz sine (grid error < 1e-6);
    # without an envelope (a ramp adds its own curvature, see test_drive)
    v = Vibration(waveform="sine", envelope="none")
    assert v.gamma(50e-9) == pytest.approx(50e-9 * (2 * math.pi * 1e3) ** 2 / G0, rel=1e-6)
    assert v.gamma(300e-9) == pytest.approx(1.21, rel=5e-3)


def test_square_wave_series_returns_to_rest_after_whole_periods():
    v = Vibration(waveform="square", harmonics=5, envelope="none")
    t = np.arange(0, 4) * 1e-3
    z, _, _ = v.kinematics(300e-9, t)
    assert np.max(np.abs(z)) < 1e-20
    # mid-plateau value of a 5-term square wave is within the Gibbs ripple of the amplitude
    zq, _, _ = v.kinematics(300e-9, np.array([0.25e-3]))
    assert abs(zq[0] / 300e-9 - 1.0) < 0.1


def test_timestep_makes_a_period_whole_steps_and_respects_the_fraction():
    s = Scene()
    dt, n = s.timestep()
    assert n * dt == pytest.approx(1e-3, rel=1e-14)
    assert dt <= s.numerics.dt_fraction * s.beads.rayleigh_time_s()
