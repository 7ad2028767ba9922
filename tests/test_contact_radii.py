"""R* of each contact from what the dump holds, against the radii LIGGGHTS used.

The bidisperse pack of tests/data/contacts (radii 20 and 32 um, grown by 4 %, see its README)
has an atoms dump at time steps 30000, 60000 and 110000 that gives the true radii.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from taplab.analysis import contact_radii as R
from taplab.analysis.contacts import pair_effective_radius
from taplab.workflow.dumps import iter_custom, iter_local, read_local

DATA = Path(__file__).parent / "data" / "contacts"
EVERY = ("pos", "vel", "id", "force", "force_normal", "force_tangential", "torque",
         "torque_normal", "torque_tangential", "history", "contactArea", "delta",
         "contactPoint", "heatFlux")


def _states():
    atoms = {s.timestep: s for s in iter_custom(DATA / "atoms.dump")}
    for snap in iter_local(DATA / "pairs.dump.gz", EVERY):
        if snap.timestep in atoms:
            a = atoms[snap.timestep]
            order = np.argsort(a["id"])
            yield snap, (a["id"][order], a["radius"][order])


def _true(snap, lookup):
    ri, rj = R.lookup(snap["id_i"], *lookup), R.lookup(snap["id_j"], *lookup)
    assert (ri > 0).all() and (rj > 0).all()
    return ri, rj


def test_each_exact_source_gives_the_radii_liggghts_used():
    n = 0
    for snap, lookup in _states():
        ri, rj = _true(snap, lookup)
        exact = ri * rj / (ri + rj)
        d = R.branch_vectors(snap["pos_i"], snap["pos_j"], snap.box, snap.periodic)
        dist = np.linalg.norm(d, axis=1)
        # radii printed with 6 digits, positions too: R* agrees to ~1e-5
        area = R.area_r_eff(dist, snap["overlap"], snap["contact_area"])
        assert np.max(np.abs(area / exact - 1)) < 1e-4
        pi, pj = R.point_radii(snap["pos_i"], d, snap["overlap"], snap["contact_point"],
                               snap.box, snap.periodic)
        assert np.max(np.abs(pi / ri - 1)) < 1e-4 and np.max(np.abs(pj / rj - 1)) < 1e-4
        ids, rad, det = R.network_radii(snap["id_i"], snap["id_j"], dist + snap["overlap"])
        assert det.all()  # a settled pack is full of triangles
        assert np.max(np.abs(rad / R.lookup(ids, *lookup) - 1)) < 2e-4
        n += 1
    assert n == 3


def test_the_estimate_is_high_by_the_size_mismatch():
    snap, lookup = list(_states())[-1]
    ri, rj = _true(snap, lookup)
    exact = ri * rj / (ri + rj)
    est = pair_effective_radius(snap.columns, box=snap.box)
    assert np.all(est >= exact * (1 - 1e-4))  # high, never low
    expected = (ri - rj) ** 2 / (4 * ri * rj)
    assert np.allclose(est / exact - 1, expected, rtol=0, atol=2e-4)
    # radius ratio 1.6: (0.6)^2 / (4 x 1.6) = 5.6 %
    assert np.max(est / exact - 1) == pytest.approx(0.36 / 6.4, abs=2e-4)


def test_pair_radii_prefers_exact_sources():
    snap, lookup = list(_states())[-1]
    ri, rj = _true(snap, lookup)
    exact = ri * rj / (ri + rj)
    full = R.pair_radii(snap.columns, snap.box, snap.periodic)
    assert full.main_source == "contactArea" and full.n_estimated == 0
    assert full.several_sizes()
    cols = {k: v for k, v in snap.columns.items() if k not in ("contact_area",)}
    assert R.pair_radii(cols, snap.box, snap.periodic).main_source == "contactPoint"
    cols.pop("contact_point")
    net = R.pair_radii(cols, snap.box, snap.periodic)
    assert net.main_source == "network" and net.n_estimated == 0
    assert np.max(np.abs(net.r_eff / exact - 1)) < 2e-4
    atoms = R.pair_radii(cols, snap.box, snap.periodic, atoms=lookup)
    assert atoms.main_source == "atoms" and np.allclose(atoms.r_eff, exact, rtol=1e-12)


def test_network_needs_an_odd_cycle_or_a_known_radius():
    # a triangle 1-2-3 with radii 1, 2, 3 and a chain 4-5-6 with radii 1, 2, 1
    ii, jj = np.array([1, 2, 3, 4, 5]), np.array([2, 3, 1, 5, 6])
    r = {1: 1.0, 2: 2.0, 3: 3.0, 4: 1.0, 5: 2.0, 6: 1.0}
    sums = np.array([r[a] + r[b] for a, b in zip(ii, jj, strict=True)])
    ids, rad, det = R.network_radii(ii, jj, sums)
    assert det.tolist() == [True, True, True, False, False, False]
    assert np.allclose(rad[:3], [1, 2, 3], rtol=1e-10) and np.isnan(rad[3:]).all()
    # a wall contact gives particle 6 its radius: the chain is determined
    ids, rad, det = R.network_radii(ii, jj, sums, known={6: 1.0})
    assert det.all() and np.allclose(rad, [r[k] for k in ids], rtol=1e-10)
    # four spheres all touching: six sums for four radii. Sums that do not fit one set of
    # radii (a wrong minimum image, shifted columns) are rejected
    ii, jj = np.array([1, 1, 1, 2, 2, 3]), np.array([2, 3, 4, 3, 4, 4])
    sums = ii + jj + 0.0
    assert np.allclose(R.network_radii(ii, jj, sums)[1], [1, 2, 3, 4], rtol=1e-10)
    sums[1] *= 1.01
    assert not R.network_radii(ii, jj, sums)[2].any()


def test_estimated_contacts_carry_their_bound():
    cols = {"pos_i": np.array([[0.0, 0, 0]]), "pos_j": np.array([[2.9, 0, 0]]),
            "overlap": np.array([0.1]), "id_i": np.array([1]), "id_j": np.array([2])}
    pr = R.pair_radii(cols)
    assert pr.n_estimated == 1 and pr.r_eff[0] == pytest.approx(0.75)
    assert not pr.several_sizes() and pr.bound == 0.0  # one contact: nothing to compare
    cols = {k: np.concatenate([v, v + (10 if k.startswith("id") else 0)]) for k, v in
            cols.items()}
    cols["pos_j"][1, 0] = 3.9  # a second, larger pair
    pr = R.pair_radii(cols)
    assert pr.several_sizes() and pr.bound == pytest.approx((2.0 - 1.5) ** 2 / (4 * 3.0))


def test_wall_radii_from_area_and_from_pos():
    s = read_local(DATA / "walls_all.dump", EVERY, "wall")
    a = next(x for x in iter_custom(DATA / "atoms.dump") if x.timestep == s.timestep)
    order = np.argsort(a["id"])
    true = R.lookup(s["id_particle"], a["id"][order], a["radius"][order])
    r, src = R.wall_radii(s.columns)
    assert np.max(np.abs(r / true - 1)) < 1e-4 and set(src) == {R.SOURCES.index("contactArea")}
    r, src = R.wall_radii({k: v for k, v in s.columns.items() if k != "contact_area"})
    assert np.max(np.abs(r / true - 1)) < 1e-4 and set(src) == {R.SOURCES.index("pos")}


def test_minimum_image_across_the_periodic_boundary():
    snap, _ = list(_states())[-1]
    raw = np.linalg.norm(snap["pos_j"] - snap["pos_i"], axis=1)
    d = np.linalg.norm(R.branch_vectors(snap["pos_i"], snap["pos_j"], snap.box,
                                        snap.periodic), axis=1)
    per = snap["periodic"]
    assert per.any() and np.all(raw[per] > 1e-4) and np.all(d < 7e-5)
    assert snap.periodic.tolist() == [True, True, False]  # pp pp ff
