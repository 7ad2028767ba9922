"""Contact statistics of a rest state, and ``taplab contacts``, on the golden pack."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from taplab.analysis.contacts import (
    Material,
    contact_forces,
    coordination,
    fit_exponential_tail,
    histogram,
    rest_state_stats,
)
from taplab.workflow.cli import main
from taplab.workflow.dumps import read_custom, read_local
from taplab.workflow.errors import InputError

PACK = Path(__file__).parent / "data" / "pack"
MATERIAL = Material(1e8, 0.25, 0.5)  # as in pack.in


def _state(k: int):
    def f(stem):
        p = PACK / f"{stem}_{k}.dump"
        return p if p.exists() else PACK / f"{stem}_{k}.dump.gz"

    pairs = read_local(f("pairs")).columns
    walls = read_local(f("walls"), kind="wall").columns
    atoms = read_custom(f("atoms"))
    rad = dict(zip(atoms["id"].tolist(), atoms["radius"].tolist(), strict=True))
    return pairs, walls, atoms, rad


def test_effective_moduli_closed_form():
    # LIGGGHTS gran_model_hertz for two bodies of one material: Y* = E / (2 (1 - nu^2)),
    # G* = E / (4 (2 - nu)(1 + nu)); exact arithmetic, so machine precision
    m = Material(7e7, 0.2, 0.3)
    assert m.effective_youngs == pytest.approx(7e7 / (2 * 0.96), rel=1e-14)
    assert m.effective_shear == pytest.approx(7e7 / (4 * 1.8 * 1.2), rel=1e-14)
    kn, kt = m.stiffness(np.array([1e-9]), np.array([1e-5]))
    assert kn[0] == pytest.approx(4 / 3 * m.effective_youngs * 1e-7, rel=1e-14)
    assert kt[0] == pytest.approx(8 * m.effective_shear * 1e-7, rel=1e-14)


def test_stiffness_matches_what_liggghts_applied():
    pairs, walls, _, rad = _state(0)
    ri = np.array([rad[i] for i in pairs["id_i"]])
    rj = np.array([rad[i] for i in pairs["id_j"]])
    kn, kt = MATERIAL.stiffness(pairs["overlap"], ri * rj / (ri + rj))
    fn = np.linalg.norm(pairs["force_normal"], axis=1)
    h = pairs["history"]
    kt_seen = -np.sum(pairs["force_tangential"] * h, 1) / np.sum(h * h, 1)
    # at rest the dashpots add only what the residual bead speeds (~1e-6 m/s) give: medians
    # agree to < 1e-3 (seen 1.5e-4 and 4.5e-4); a wrong Y* or G* convention is off by > 10 %
    assert np.median(np.abs(fn / (kn * pairs["overlap"]) - 1)) < 1e-3
    assert np.median(np.abs(kt_seen / kt - 1)) < 2e-3
    # walls: R* = r of the particle
    r = np.array([rad[i] for i in walls["id_particle"]])
    knw, _ = MATERIAL.stiffness(walls["overlap"], r)
    fnw = np.linalg.norm(walls["force_normal"], axis=1)
    assert np.median(np.abs(fnw / (knw * walls["overlap"]) - 1)) < 1e-3


def test_geometric_radius_close_to_exact():
    pairs, _, _, rad = _state(0)
    exact = contact_forces(MATERIAL, pairs, radius_of=rad)
    box = np.array([[0, 0.3e-3], [0, 0.3e-3], [-5e-5, 8e-4]])
    geom = contact_forces(MATERIAL, pairs, box=box)
    # R* = (r_i + r_j)/4 is low by ((r_i - r_j)/(r_i + r_j))^2 = (2/45)^2 = 0.2 % at most for
    # the 21.5/23.5 um mixture; k_t goes as sqrt(R*): <= 0.1 %
    assert np.max(np.abs(geom.kt / exact.kt - 1)) < 1.1e-3


def test_coulomb_limit_from_the_spring():
    pairs, walls, _, rad = _state(3)  # after the strong tap
    f = contact_forces(MATERIAL, pairs, walls, radius_of=rad)
    m = f.mobilisation
    # the spring is truncated to mu F_n: nothing beyond 1 + 1e-3 (F_n includes a dashpot
    # part of ~1e-4 F_n at rest, and dumps round at 1e-12)
    assert np.nanmax(m) < 1 + 1e-3
    at = f.at_limit()
    assert 0.03 < at.mean() < 0.15  # "a few percent" in static DEM packs; seen 7.3 %
    # the raw ratio flags contacts that are not at the limit (dashpot of creeping beads)
    raw = np.nan_to_num(f.raw_mobilisation)
    assert np.sum(raw > 1 + 1e-2) > 0 and np.all(m[raw > 1 + 1e-2] < 1 + 1e-3)
    # the settled pack relaxed off the limit before it was dumped
    p0, w0, _, r0 = _state(0)
    assert contact_forces(MATERIAL, p0, w0, radius_of=r0).at_limit().sum() == 0


def test_coordination_and_rattlers():
    # a triangle 1-2-3, a chain 3-4-5 hanging off it, and 6 resting on a wall
    ids = np.arange(1, 7)
    pi = np.array([1, 2, 3, 3, 4])
    pj = np.array([2, 3, 1, 4, 5])
    c = coordination((pi, pj), wall_ids=np.array([6]), particle_ids=ids)
    assert c["coordination"] == pytest.approx((2 * 5 + 1) / 6)
    # 5 has one contact, then 4 has one, 6 has one: all three are rattlers
    assert c["rattler_fraction"] == pytest.approx(0.5)
    assert c["coordination_no_rattlers"] == pytest.approx(2.0)


def test_histogram_is_a_density():
    rng = np.random.default_rng(3)
    x = rng.exponential(1.0, 50000)
    h = histogram(x, np.linspace(0, 60, 121))
    assert np.sum(h.density * np.diff(h.edges)) == pytest.approx(1.0, abs=1e-12)


def test_tail_fit_recovers_exponential():
    rng = np.random.default_rng(4)
    f = rng.exponential(1 / 1.5, 20000)
    fit = fit_exponential_tail(f, lower=1.0)
    # maximum likelihood on ~4600 tail values: 3 standard errors
    assert abs(fit["beta"] - 1.5) < 3 * fit["beta_stderr"]


def test_rest_state_stats_of_the_golden_pack():
    """The golden dumps are fixed (tests/data/pack/README.md): their statistics are pinned.

    What can move them is only floating-point summation order (1e-15) or a change in the
    analysis: the mean normal force to 1e-9 relative, the coordination numbers exactly (ratios
    of integers), the tail's rate to 1e-9. Physically: a bead pack under its own buoyant
    weight has a mean normal force of a few m g' (m g' = 1.2e-10 kg x 5.89 m/s^2 = 7e-10 N;
    here 3.0 m g'), and Silbert (2010) gives Z ~ 4.5 for a gravity-settled pack at mu = 0.5.
    """
    pairs, walls, atoms, rad = _state(0)
    f = contact_forces(MATERIAL, pairs, walls, radius_of=rad)
    s = rest_state_stats(f, (pairs["id_i"], pairs["id_j"]), walls["id_particle"], atoms["id"])
    assert s.n_contacts == 479 + 33
    assert s.mean_fn == pytest.approx(2.1107241827607185e-09, rel=1e-9)
    assert s.coordination["coordination_no_rattlers"] == pytest.approx(329 / 73, rel=1e-14)
    assert s.coordination["coordination"] <= s.coordination["coordination_no_rattlers"]
    assert np.sum(s.fn_linear.density * np.diff(s.fn_linear.edges)) == pytest.approx(1, abs=.01)
    assert s.tail["beta"] == pytest.approx(1.025285184593373, rel=1e-9)


@pytest.mark.parametrize("k", range(4))
def test_the_floor_carries_the_buoyant_weight_of_the_golden_pack(k):
    """At rest the floor's contact forces carry the pile's buoyant weight, sum(m) g' with
    rho = 2500 kg/m^3 and g' = 5.89 m/s^2 (pack.in; no overburden on this pack): the drag is
    gone and the periodic sides carry nothing. Measured: 4e-4, 1e-6, 1e-6 and 2.8e-3 (the pack
    after the strong tap still creeps when its relaxation stops) of the weight; 0.5 % is the
    tolerance, so a 1 % error in the wall forces or the weight fails."""
    _, walls, atoms, _ = _state(k)
    weight = float(np.sum(2500.0 * 4 / 3 * np.pi * atoms["radius"] ** 3)) * 5.89
    assert np.sum(walls["force"][:, 2]) == pytest.approx(weight, rel=5e-3)
    assert np.sum(walls["force_normal"][:, 2]) == pytest.approx(weight, rel=5e-3)
    # the floor is flat: its normal forces point up, their lateral sum vanishes
    assert np.all(walls["force_normal"][:, 2] > 0)
    assert np.abs(np.sum(walls["force_normal"][:, :2], axis=0)).max() < 1e-6 * weight


def test_material_rejects_nonsense():
    with pytest.raises(InputError, match="poisson_ratio"):
        Material(1e8, 0.7, 0.5)


def test_cli_contacts_json(capsys):
    rc = main(["contacts", str(PACK / "pairs_0.dump"), str(PACK / "pairs_3.dump.gz"),
               "--friction", "0.5", "--youngs-modulus", "1e8", "--poisson", "0.25",
               "--atoms", str(PACK / "atoms_0.dump"), "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    rows = out["snapshots"]
    assert [r["n_contacts"] for r in rows] == [479, 460]
    for key in ("timestep", "mean_fn", "coordination", "fraction_at_coulomb_limit"):
        assert key in rows[0]
    assert rows[0]["fraction_at_coulomb_limit"] == 0.0
    assert rows[1]["fraction_at_coulomb_limit"] > 0.03
    # pairs only: Z = 2 N_pairs / N_particles
    assert rows[0]["coordination"] == pytest.approx(2 * 479 / 223)


def test_cli_contacts_table_and_errors(capsys):
    args = [str(PACK / "pairs_0.dump"), "--youngs-modulus", "1e8", "--poisson", "0.25"]
    assert main(["contacts", *args, "--friction", "0.5"]) == 0
    assert "479" in capsys.readouterr().out
    assert main(["contacts", *args, "--friction", "-1"]) == 2
    assert "--friction = -1.0" in capsys.readouterr().err
    assert main(["contacts", "nonexistent.dump", "--friction", "0.5", "--youngs-modulus",
                 "1e8", "--poisson", "0.25"]) == 2
    assert main(["contacts", *args, "--friction", "0.5", "--columns", "pos,id,force"]) == 2


def test_reduced_radius_is_hertz_r_star():
    from taplab.analysis.contacts import reduced_radius

    # two equal spheres: R/2; 21.5 and 23.5 um: 505.25/45 um; a sphere on a wall: its radius
    assert float(reduced_radius(22.5e-6, 22.5e-6)) == pytest.approx(11.25e-6, rel=1e-15)
    assert float(reduced_radius(21.5e-6, 23.5e-6)) == pytest.approx(505.25e-6 / 45, rel=1e-15)
    assert float(reduced_radius(21.5e-6)) == 21.5e-6
