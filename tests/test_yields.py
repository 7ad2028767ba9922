"""Yield events between rest states: lost, created and slid contacts, omega_y and P_rej.

The golden pack (tests/data/pack, see its README) has four rest states: settled (0), after an
elastic load-unload (1), after a tap far too weak to slide anything (2) and after a strong
tap (3). The real LIGGGHTS deck that wrote them is rerun by the integration test.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from taplab.analysis.contacts import Material
from taplab.analysis.yield_stats import binomial_interval, omega_y
from taplab.analysis.yields import ContactState, detect_yields, pair_keys
from taplab.workflow.dumps import PAIR_KEYWORDS, iter_custom, iter_local

DATA = Path(__file__).parent / "data" / "pack"
MATERIAL = Material(1e8, 0.25, 0.5)  # as in pack.in
PERIOD = np.array([0.3e-3, 0.3e-3, np.inf])  # periodic 0.3 mm cell along x and y


def _file(stem: str, k: int, folder: Path = DATA) -> Path:
    plain = folder / f"{stem}_{k}.dump"
    return plain if plain.exists() else folder / f"{stem}_{k}.dump.gz"


def load_state(k: int, folder: Path = DATA) -> ContactState:
    pairs = next(iter_local(_file("pairs", k, folder), PAIR_KEYWORDS, "pair"))
    walls = next(iter_local(_file("walls", k, folder), PAIR_KEYWORDS, "wall"))
    atoms = next(iter_custom(_file("atoms", k, folder)))
    return ContactState(atoms["id"], atoms["position"], atoms["radius"], pairs.columns,
                        walls.columns, period=PERIOD)


def build_run(root, folder: Path = DATA) -> Path:
    """A run directory laid out as in taplab.workflow.layout, from the golden dumps."""
    import h5py
    from taplab.workflow import store

    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    params = {"scene": {"beads": {"youngs_modulus_pa": 1e8, "poisson_ratio": 0.25,
                                  "friction": 0.5, "diameter_m": 45e-6},
                        "cell": {"window_x_m": 0.3e-3, "window_y_m": 0.3e-3,
                                 "periodic_x": True, "periodic_y": True}}}
    store.write_json_atomic(root / "params.json", params)
    taps = [{"index": 1, "stage": "elastic", "amplitude_m": 0.0, "gamma": 0.0},
            {"index": 2, "stage": "weak", "amplitude_m": 1e-12, "gamma": 4e-4},
            {"index": 3, "stage": "strong", "amplitude_m": 1e-7, "gamma": 40.3}]
    for t in taps:
        t.update(phi_surface=None, phi_bulk=None, sliding_fraction=None)
    store.write_json_atomic(root / "summary.json", {"taps": taps})
    with h5py.File(root / "run.h5", "w") as h5:
        tg = h5.create_group("taps")
        store.put(tg, "index", [t["index"] for t in taps], "1")
        store.put(tg, "stage", [t["stage"] for t in taps], "1")
        store.put(tg, "amplitude_m", [t["amplitude_m"] for t in taps], "m")
        store.put(tg, "sliding_fraction", [np.nan] * 3, "1")
        for k in range(4):
            g = h5.create_group(f"states/{k:06d}")
            atoms = next(iter_custom(_file("atoms", k, folder)))
            g.attrs.update(tap=k, stage="test", timestep=atoms.timestep)
            p = g.create_group("particles")
            for name, unit in (("id", "1"), ("type", "1"), ("position", "m"), ("radius", "m"),
                               ("velocity", "m/s")):
                store.put(p, name, atoms[name], unit)
            for grp, kind in (("pairs", "pair"), ("walls", "wall")):
                snap = next(iter_local(_file(grp, k, folder), PAIR_KEYWORDS, kind))
                q = g.create_group(grp)
                for name, arr in snap.columns.items():
                    if name == "periodic":
                        continue
                    unit = ("1" if name.startswith("id") else "N" if name.startswith("force")
                            else "m")
                    store.put(q, name, arr, unit)
    return root


@pytest.fixture(scope="module")
def states():
    return [load_state(k) for k in range(4)]


def test_elastic_load_unload_slides_nothing(states):
    ev = detect_yields(states[0], states[1], MATERIAL)
    s = ev.summary()
    assert s["slid"] == 0 and s["lost"] == 0
    # the spring change is explained by the fitted motion to < 1e-4 of its elastic range
    # (seen 3.2e-5: linearised rotations and 12-digit dumps); the slide threshold is 1e-2
    assert s["max_slip_kept"] < 1e-4
    # beads turned by ~6e-6 rad: far inside the linear range of the rotation fit
    assert s["n_uncertain"] == 0 and s["max_rotation_rad"] < 1e-4
    # the overdamped pack still creeps: one grazing contact (F_n = 0.002 <F_n>) may form
    assert ev.yield_fraction < 0.005


def test_weak_tap_slides_essentially_nothing(states):
    ev = detect_yields(states[1], states[2], MATERIAL)
    # the only event is the grazing contact formed during the creep above
    assert ev.yield_fraction < 0.005
    assert ev.lost.sum() == 0


def test_strong_tap_slides_many(states):
    ev = detect_yields(states[2], states[3], MATERIAL)
    # a 40 g tap lifts the pile: most contacts slide or break
    assert ev.yield_fraction > 0.5
    assert ev.slid_before.sum() > 300 and ev.lost.sum() > 10 and ev.created.sum() > 10
    assert ev.slid.sum() == ev.slid_before.sum()  # the same contacts, seen from either state
    # F counts each old contact once: at most 1, however many contacts the tap created
    n_old = ev.lost.sum() + ev.slid_before.sum()
    assert ev.yield_fraction == pytest.approx(n_old / ev.n_before, abs=1e-15)
    assert ev.yield_fraction <= 1.0 and ev.created_fraction > 0
    assert ev.created_fraction == pytest.approx(ev.created.sum() / ev.n_after, abs=1e-15)
    # by absolute slip: lost count at every threshold, and the fraction falls as it grows
    by = ev.fraction_by_slip_m()
    assert list(by) == ["1e-10", "1e-09", "1e-08"]
    assert ev.lost.sum() / ev.n_before <= by["1e-08"] <= by["1e-09"] <= by["1e-10"] <= 1.0
    # beads turned by up to ~0.1 rad: some verdicts rest on a linearisation past its range
    assert 0 < ev.n_uncertain < ev.slid_before.sum()


def test_identical_states_and_swapped_order(states):
    ev = detect_yields(states[0], states[0], MATERIAL)
    assert ev.yield_fraction == 0.0
    # list every pair of the second state as (j, i): its spring refers to the other bead
    a = states[1]
    p = dict(a.pairs)
    p["id_i"], p["id_j"] = a.pairs["id_j"], a.pairs["id_i"]
    p["history"] = -np.asarray(a.pairs["history"])
    swapped = ContactState(a.particle_id, a.position, a.radius, p, a.walls, period=a.period)
    k1, s1 = pair_keys(a.pairs)
    k2, s2 = pair_keys(p)
    assert np.array_equal(k1, k2) and np.array_equal(s1, -s2)
    e1 = detect_yields(states[0], a, MATERIAL)
    e2 = detect_yields(states[0], swapped, MATERIAL)
    assert np.array_equal(e1.slid, e2.slid)
    assert np.allclose(e1.slip, e2.slip, equal_nan=True, rtol=1e-6, atol=1e-12)


def test_constructed_slide_is_found(states):
    a = states[1]
    p = {k: np.array(v, copy=True) for k, v in a.pairs.items()}
    fn = np.linalg.norm(p["force_normal"], axis=1)
    k = int(np.argmax(fn))  # a well-loaded contact
    # shorten its spring by 30 % of its range, as a slide would
    r_i = a.radius[a.index_of(p["id_i"][k:k + 1])][0]
    r_j = a.radius[a.index_of(p["id_j"][k:k + 1])][0]
    _, kt = MATERIAL.stiffness(p["overlap"][k:k + 1], np.array([r_i * r_j / (r_i + r_j)]))
    xi = p["history"][k]
    p["history"][k] = xi - 0.3 * MATERIAL.friction * fn[k] / kt[0] * xi / np.linalg.norm(xi)
    slid_state = ContactState(a.particle_id, a.position, a.radius, p, a.walls, period=a.period)
    ev = detect_yields(states[0], slid_state, MATERIAL)
    assert np.flatnonzero(ev.slid).tolist() == [k]
    kb = np.flatnonzero(pair_keys(states[0].pairs)[0] == pair_keys(p)[0][k])[0]
    # the fitted rotations of its two beads absorb a little of one contact's change (their
    # other ~8 contacts hold them): most of the 0.3 remains
    assert 0.2 < ev.slip[kb] < 0.32


def test_omega_y_fit_recovers_the_model():
    rng = np.random.default_rng(7)
    depth = rng.exponential(0.3, 20000)
    for a, ds in ((1.0, 0.05), (0.5, 0.1)):
        y = rng.random(depth.size) < a * np.exp(-depth / ds)
        om = omega_y(depth, y)
        # maximum likelihood: within 4 standard errors (20000 contacts)
        assert abs(om.dsigma - ds) < 4 * om.dsigma_stderr
        assert om.amplitude == pytest.approx(a, abs=0.05)
        assert np.nansum(om.n) == depth.size and np.nansum(om.k) == y.sum()


def test_binomial_interval_exact_ends():
    lo, hi = binomial_interval(np.array([0, 10]), np.array([10, 10]))
    # Clopper-Pearson at k = 0: upper end 1 - (alpha/2)^(1/n); at k = n: lower end (alpha/2)^(1/n)
    assert lo[0] == 0 and hi[0] == pytest.approx(1 - 0.025 ** 0.1, rel=1e-10)
    assert hi[1] == 1 and lo[1] == pytest.approx(0.025 ** 0.1, rel=1e-10)


def test_analyze_run(tmp_path, capsys):
    import h5py
    from taplab.workflow.cli import main

    run = build_run(tmp_path / "run")
    assert main(["analyze", str(run)]) == 0
    summary = json.loads((run / "summary.json").read_text())
    F = [t["sliding_fraction"] for t in summary["taps"]]
    assert F[0] < 0.005 and F[1] < 0.005 and F[2] > 0.5
    assert all(0.5 < t["phi_surface"] < 0.7 for t in summary["taps"])
    with h5py.File(run / "run.h5", "r") as h5:
        assert h5["analysis/yields/000003/slid"].shape == h5["states/000003/pairs/id_i"].shape
        assert np.allclose(h5["taps/sliding_fraction"][()], F)
        missing = []
        h5["analysis"].visititems(lambda n, o: missing.append(n) if isinstance(o, h5py.Dataset)
                                  and "units" not in o.attrs else None)
        assert missing == []
        assert h5["analysis/yields/depth_edges"].attrs["units"] == "N"
        assert h5["analysis"].attrs["mu"] == 0.5
    for name in ("force_distribution", "omega_y", "yield_fraction", "mobilisation", "joint"):
        assert (run / "figures" / f"contacts_{name}.png").stat().st_size > 1000
    # a second pass gives the same answer (the file is rewritten, not appended to)
    assert main(["analyze", str(run), "--no-figures"]) == 0
    again = json.loads((run / "summary.json").read_text())
    assert [t["sliding_fraction"] for t in again["taps"]] == F


def test_analyze_bad_input(tmp_path):
    from taplab.workflow.cli import main

    assert main(["analyze", str(tmp_path / "nothing")]) == 2
    import fcntl

    run = build_run(tmp_path / "run")
    with open(run / "lock", "w") as held:  # a live run holds the lock: refused
        held.write("12345")
        held.flush()
        fcntl.flock(held.fileno(), fcntl.LOCK_EX)
        assert main(["analyze", str(run)]) == 2
    params = json.loads((run / "params.json").read_text())
    del params["scene"]["beads"]["friction"]
    (run / "params.json").write_text(json.dumps(params))
    assert main(["analyze", str(run), "--ignore-lock"]) == 2


def _liggghts(exe: str, deck: str, out: Path, **variables) -> None:
    args = [exe, "-in", str(DATA / deck), "-var", "out", str(out)]
    for name, value in variables.items():
        args += ["-var", name, str(value)]
    args += ["-log", str(out / "log.lammps"), "-screen", "/dev/null"]
    r = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, (out / "log.lammps").read_text()[-2000:]


@pytest.fixture(scope="module")
def deck_run(tmp_path_factory, liggghts_bin):
    """The golden deck pack.in run afresh (~20 s): its dumps and its settled.restart.

    The binary is conftest's (``TAPLAB_LIGGGHTS`` or ``liggghts``); its tests carry the
    ``liggghts`` marker, so a missing binary skips them on a developer's machine and fails
    them in CI.
    """
    out = tmp_path_factory.mktemp("pack")
    shutil.copy(DATA / "floor.stl", out / "floor.stl")
    _liggghts(liggghts_bin, "pack.in", out, stl=out / "floor.stl")
    return out


@pytest.mark.liggghts
def test_deck_reproduces_the_detector_cases(deck_run):
    """Classify the rest states of a fresh run of the golden deck."""
    st = [load_state(k, deck_run) for k in range(4)]
    f = [detect_yields(st[k], st[k + 1], MATERIAL).yield_fraction for k in range(3)]
    assert f[0] < 0.005 and f[1] < 0.005 and f[2] > 0.5
    # one rank, same deck, same build: LIGGGHTS is deterministic, the golden files repeat
    gold = load_state(0)
    assert np.array_equal(gold.position, st[0].position)


def test_a_kept_state_gap_is_not_bridged(tmp_path, states):
    """Yields only between consecutive kept states: with state 1 gone (as a log schedule
    leaves taps without the state before), taps 1 and 2 get no F (state 0 -> 2 would count
    two taps' yields as one), and tap 3's F is detect_yields' on states 2 and 3 exactly."""
    import h5py
    from taplab.workflow.cli import main

    run = build_run(tmp_path / "run")
    with h5py.File(run / "run.h5", "r+") as h5:
        del h5["states/000001"]
    assert main(["analyze", str(run), "--no-figures"]) == 0
    summary = json.loads((run / "summary.json").read_text())
    F = [t["sliding_fraction"] for t in summary["taps"]]
    assert F[0] is None and F[1] is None
    assert F[2] == pytest.approx(detect_yields(states[2], states[3], MATERIAL).yield_fraction,
                                 abs=1e-12)
    with h5py.File(run / "run.h5") as h5:
        assert h5["analysis/yields/tap"][()].tolist() == [3]
        assert np.isnan(h5["taps/sliding_fraction"][()][:2]).all()


def test_analyze_states_kept_without_particles_or_contacts(tmp_path):
    import h5py
    from taplab.workflow.cli import main

    run = build_run(tmp_path / "run")
    with h5py.File(run / "run.h5", "r+") as h5:
        del h5["states/000002/particles"]  # contacts only: statistics, but no yields
        del h5["states/000000/pairs"]  # particles only: nothing to analyse
    assert main(["analyze", str(run), "--no-figures"]) == 0
    summary = json.loads((run / "summary.json").read_text())
    assert [t["sliding_fraction"] for t in summary["taps"]] == [None, None, None]
    with h5py.File(run / "run.h5", "r") as h5:
        assert h5["analysis/states/tap"][()].tolist() == [1, 2, 3]
        # R* from the geometry agrees with the exact one to 0.1 % in k_t (test_contacts)
        z = h5["analysis/states/coordination"][()]
        assert np.all(np.isfinite(z))


@pytest.mark.liggghts
def test_yield_fraction_grows_with_tap_amplitude(deck_run, tmp_path, liggghts_bin):
    """Taps of 1e-11, 1e-10, 1e-9 m on the settled pack (sweep.in, ~4 s): F grows."""
    shutil.copy(DATA / "floor.stl", tmp_path / "floor.stl")
    _liggghts(liggghts_bin, "sweep.in", tmp_path, stl=tmp_path / "floor.stl",
              restart=deck_run / "settled.restart")
    st = [load_state(k, tmp_path) for k in range(4)]
    # the restart carries the contact springs: state 0 is the settled state of pack.in
    assert np.array_equal(st[0].pairs["history"], load_state(0, deck_run).pairs["history"])
    ev = [detect_yields(st[k], st[k + 1], MATERIAL) for k in range(3)]
    yielded = np.array([e.yield_fraction for e in ev])
    # seen: 0.002, 0.38, 0.83 - a tap of 1e-11 m (a tenth of the springs' elastic range
    # mu F_n / k_t ~ 1e-10 m) slides almost nothing, 1e-9 m slides most
    assert yielded[0] < 0.01
    assert 0.05 < yielded[1] < yielded[2]
    assert yielded[2] > 0.6
