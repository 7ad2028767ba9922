"""Integration tests on the shipped tiny protocol against the real LIGGGHTS (~140 beads)."""

from __future__ import annotations

import json
import math
import subprocess

import h5py
import numpy as np
import pytest
from taplab.analysis.pipeline.readers import loaded_beads, loaded_layer, sorted_state
from taplab.workflow import deck, overburden, protocol
from taplab.workflow.rundata import RunData

pytestmark = pytest.mark.liggghts


def test_run_writes_summary_h5_and_every_tap(tiny_run):
    s = json.loads((tiny_run / "summary.json").read_text())
    proto = protocol.read("tiny")
    n_taps = sum(st.taps for st in proto.stages[1:])
    assert s["status"] == "complete"
    assert s["liggghts_version"].startswith("3.8")
    assert s["n_particles"] == proto.scene.cell.count(proto.scene.beads)
    assert [t["index"] for t in s["taps"]] == list(range(1, n_taps + 1))
    for t in s["taps"]:
        assert {"index", "stage", "amplitude_m", "gamma", "phi_surface", "phi_bulk",
                "sliding_fraction"} <= set(t)
        assert t["gamma"] == pytest.approx(proto.scene.vibration.gamma(t["amplitude_m"]))
    with h5py.File(tiny_run / "run.h5") as h5:
        assert h5["taps/phi_surface"].attrs["units"] == "1"
        assert set(h5["taps/quiet"][()]) <= {0.0, 1.0}
        st = h5["states/000003"]
        assert st["particles/position"].attrs["units"] == "m"
        assert st["pairs/force_normal"].attrs["units"] == "N"
        assert st["pairs/history"].attrs["units"] == "m"
        assert len(st["particles/id"]) == s["n_particles"]
        assert st["pairs/id_i"].dtype == np.int64


def test_quiet_is_the_decks_own_end_of_the_relaxation(tiny_run):
    """A tap is the drive (whole periods) then relaxation checks of check_steps each, between
    min_checks and max_checks of them: a tap flagged not quiet ran every check (the cap ended
    it), a quiet one at most that many. Counted from the step counts LIGGGHTS reports."""
    s = json.loads((tiny_run / "summary.json").read_text())
    proto = protocol.read("tiny")
    sc = proto.scene
    dt, nper = sc.timestep()
    check = max(1, round(sc.relaxation.check_interval_s / dt))
    max_checks = math.ceil(sc.relaxation.max_s / (check * dt) - 1e-9)
    assert all(isinstance(t["quiet"], bool) for t in s["taps"])
    assert any(not t["quiet"] for t in s["taps"])  # the strong taps reach the cap
    assert any(t["quiet"] for t in s["taps"])
    for t in s["taps"]:
        drive = nper * sum(ph.cycles for ph in sc.vibration.phases(t["amplitude_m"]))
        checks, rest = divmod(t["steps"] - drive, check)
        assert rest == 0 and 1 <= checks <= max_checks, t
        if not t["quiet"]:
            assert checks == max_checks, t
    for entry in s["stages"][1:]:
        mine = [t for t in s["taps"] if t["stage_index"] == entry["index"]]
        assert entry["taps_not_quiet"] == sum(not t["quiet"] for t in mine)


def test_a_summary_written_before_quiet_gets_it_when_read(tiny_run, tmp_path):
    import shutil

    from taplab.workflow.rundata import RunData

    copy = tmp_path / "run"
    shutil.copytree(tiny_run, copy, symlinks=True)
    s = json.loads((copy / "summary.json").read_text())
    want = [t["quiet"] for t in s["taps"]]
    counts = [e.get("taps_not_quiet") for e in s["stages"]]
    for t in s["taps"]:
        del t["quiet"]
    resettles = [e.get("resettle", "absent") for e in s["stages"]]
    assert resettles == ["absent"] + [None] * (len(s["stages"]) - 1)  # one modulus throughout
    for e in s["stages"]:
        e.pop("taps_not_quiet", None)
        e.pop("resettle", None)
    (copy / "summary.json").write_text(json.dumps(s))
    read = RunData(copy).summary
    assert [t["quiet"] for t in read["taps"]] == want
    assert [e.get("taps_not_quiet") for e in read["stages"]] == counts
    assert [e.get("resettle", "absent") for e in read["stages"]] == resettles
    # a record cut down by hand: the summary is still read, as it was written
    (copy / "summary.json").write_text(json.dumps(s))
    rec = next((copy / "stages").glob("01-*/seg0000/record.json"))
    rec.unlink()
    rec.write_text(json.dumps({"taps": [{"index": 1}]}))
    read = RunData(copy).summary
    assert [t["index"] for t in read["taps"]] == [t["index"] for t in s["taps"]]


def test_settled_pack_is_a_random_pack_carried_by_the_walls(tiny_run):
    """Loose random pack (friction 0.5): phi_bulk between random loose and random close.

    The wall load must equal the buoyant weight sum(m) g' plus the overburden P Lx Ly on the
    top layer: at rest the drag vanishes and the load has nowhere else to go. 2% covers the
    residual kinetic energy and the inertia of beads still settling (measured: < 0.1%).
    """
    s = json.loads((tiny_run / "summary.json").read_text())
    with h5py.File(tiny_run / "run.h5") as h5:
        r = h5["states/000000/particles/radius"][()]
    proto = protocol.read("tiny")
    weight = float(np.sum(proto.scene.beads.density_kg_m3 * 4 / 3 * math.pi * r**3))
    lx, ly = proto.scene.cell.window(proto.scene.beads)
    assert proto.scene.lid_pressure() > 0  # the shipped protocols carry an overburden
    weight = weight * proto.scene.gravity + proto.scene.lid_pressure() * lx * ly
    assert s["initial"]["wall_load_N"] == pytest.approx(weight, rel=0.02)
    for t in s["taps"]:
        assert t["wall_load_N"] == pytest.approx(weight, rel=0.02)
    # random loose packing of frictional spheres ~0.55, random close packing 0.64; a window
    # this small scatters by ~0.02 around its mean.
    assert 0.53 < s["initial"]["phi_bulk"] < 0.64


def test_cell_follows_the_commanded_waveform_and_returns_to_rest(tiny_run, tmp_path,
                                                                  liggghts_bin):
    """The mesh's reference point against the commanded motion, phase after phase.

    LIGGGHTS advances the mesh with the analytic velocity, position += v(t_n) dt, which is the
    midpoint rule of each phase's series: the mesh sits at z(t + dt/2) - z(dt/2) to O(dt^2),
    and z(dt/2) vanishes to O(dt^3) because every phase of the enveloped drive starts at rest.
    Against that the error must be below 1e-3 of the amplitude (measured 3e-6); the unshifted
    motion differs by at most dt * max|v| (1% of A here), physically a 0.13 us lag. After the
    tap the cell is at rest where it started (round-off).
    """
    proto = protocol.read("tiny")
    dt, n = proto.scene.timestep()
    prep = tiny_run / "stages" / "00-prepare" / "seg0000"
    for f in ("end.restart", "cell.stl"):
        (tmp_path / f).write_bytes((prep / f).read_bytes())
    (tmp_path / "dumps").mkdir()
    amp = proto.stages[2].amplitude_m
    text = deck.render_taps(proto, 2, 1, 1, "end.restart", [], [])
    (tmp_path / "deck.in").write_text(text.replace("thermo          1000000000",
                                                   "thermo          7"))
    subprocess.run([liggghts_bin, "-in", "deck.in", "-log", "log", "-screen", "/dev/null"],
                   cwd=tmp_path, check=True, stdin=subprocess.DEVNULL)
    rows = [(int(f[0]), float(f[4])) for f in (ln.split() for ln in open(tmp_path / "log"))
            if len(f) == 5 and f[0].isdigit()]
    steps, z = np.array(rows).T
    steps -= steps[0]
    during = steps <= proto.scene.vibration.cycles * n
    vib = proto.scene.vibration
    t = steps[during] * dt
    assert len(vib.phases(amp)) > 1  # the ramps of the shipped envelope are exercised
    zc = vib.kinematics(amp, t + dt / 2)[0]
    assert np.max(np.abs(z[during] - zc)) < 1e-3 * amp
    tap = vib.cycles / vib.frequency_hz
    vmax = np.max(np.abs(vib.kinematics(amp, np.linspace(0, tap, 20001))[1]))
    zs = vib.kinematics(amp, t)[0]
    assert np.max(np.abs(z[during] - zs)) <= dt * vmax * 1.01
    # after the tap the cell is back at rest: round-off only
    assert np.max(np.abs(z[~during])) < 1e-9 * amp


def test_strong_taps_compact_a_loose_pack_more_than_gentle_ones(tmp_path, monkeypatch,
                                                                 liggghts_bin):
    """From one loose pack (shared through the stage cache), 3 strong or 3 gentle taps.

    phi_com (from the centre of mass, printed by LIGGGHTS at every rest state) resolves
    changes of 1e-4 on 140 beads. Strong taps (Gamma = 1.54) must compact the loose pack, and
    at least 5 times as much as gentle ones (Gamma = 0.26) do (measured on a 6-diameter pack:
    23 times); the margin leaves room for the gentle taps' own compaction of a loose pack,
    which the paper also reports.
    """
    from taplab.workflow.runner import Runner, RunOptions

    monkeypatch.setenv("TAPLAB_CACHE", str(tmp_path / "cache"))
    base = {"scene": {"cell": {"window_x_diameters": 5.0, "window_y_diameters": 5.0,
                               "fill_height_diameters": 5.0},
                      "vibration": {"cycles": 2}, "relaxation": {"max_s": 6e-3}},
            "stages": [{"kind": "prepare"}]}
    gain = {}
    for kind, amp in (("compact", 300e-9), ("gentle", 50e-9)):
        doc = {**base, "stages": [*base["stages"],
                                  {"kind": kind, "amplitude_m": amp, "taps": 3,
                                   "keep_contacts": "none"}]}
        s = Runner(protocol.from_dict(doc), tmp_path / kind, RunOptions(progress=False)).run()
        gain[kind] = s["taps"][-1]["phi_com"] - s["initial"]["phi_com"]
    # the second run reused the first one's preparation
    assert (tmp_path / "cache").is_dir()
    assert gain["compact"] > 1e-3
    assert gain["compact"] > 5 * gain["gentle"]


def test_overburden_on_the_top_layer_is_carried_by_the_walls(tmp_path, monkeypatch):
    """With a lid pressure P the walls carry the buoyant weight plus P Lx Ly.

    At rest nothing else can hold the load; 1% covers residual motion (measured 1e-4).
    """
    from taplab.workflow.runner import Runner, RunOptions

    monkeypatch.setenv("TAPLAB_CACHE", "off")
    doc = {"scene": {"cell": {"window_x_diameters": 5.0, "window_y_diameters": 5.0,
                              "fill_height_diameters": 5.0, "lid_pressure_pa": 180.0},
                     "vibration": {"cycles": 2}, "relaxation": {"max_s": 3e-3}},
           "stages": [{"kind": "prepare"}, {"kind": "gentle", "taps": 1}]}
    proto = protocol.from_dict(doc)
    s = Runner(proto, tmp_path / "r", RunOptions(progress=False)).run()
    with h5py.File(tmp_path / "r" / "run.h5") as h5:
        r = h5["states/000000/particles/radius"][()]
    weight = float(np.sum(proto.scene.beads.density_kg_m3 * 4 / 3 * math.pi * r**3))
    lx, ly = proto.scene.cell.window(proto.scene.beads)
    load = weight * proto.scene.gravity + 180.0 * lx * ly
    assert s["initial"]["wall_load_N"] == pytest.approx(load, rel=0.01)
    assert s["taps"][-1]["wall_load_N"] == pytest.approx(load, rel=0.01)


def test_strong_taps_load_the_top_layer_of_the_pile_as_it_lies(tiny_run):
    """Before each strong tap the overburden goes to the beads within lid_layer_diameters of
    the topmost centre, read from the pile at rest after the previous tap; gentle taps keep
    that layer. The count LIGGGHTS prints in each tap's line (summary.json's loaded_beads),
    and the group it dumps with each kept state, are compared with the same rule applied to
    the kept state: integers, so exact (the kept positions carry 12 significant digits,
    %.12g, 1e-16 m here; no centre lies that close to the boundary in this pack)."""
    proto = protocol.read("tiny")
    layer = proto.scene.cell.lid_layer_diameters * proto.scene.beads.diameter_m
    assert proto.scene.cell.lid_reselect
    taps = json.loads((tiny_run / "summary.json").read_text())["taps"]
    printed = {t["index"]: t["loaded_beads"] for t in taps
               if t["stage"] in overburden.RESELECTING_KINDS}
    first_gentle = min(t["index"] for t in taps if t["stage"] == "gentle")
    assert printed and all(n is not None for n in printed.values())
    # a gentle tap carries the count of the last strong tap before it
    count = None
    for t in taps:
        count = printed.get(t["index"], count)
        assert t["loaded_beads"] == count, t["index"]
    with RunData(tiny_run) as data:
        for tap, n_lid in printed.items():
            ids, pos = sorted_state(data, tap - 1)
            rule = overburden.top_layer(pos[:, 2], layer)
            assert n_lid == int(np.sum(rule)), tap
            assert 0 < n_lid < ids.size
            # the group LIGGGHTS dumped with the tap's end state is the one the rule chose
            np.testing.assert_array_equal(loaded_beads(data, tap), rule, err_msg=str(tap))
        # gentle taps keep the group the last strong tap left
        for t in taps:
            if t["stage"] == "gentle":
                np.testing.assert_array_equal(loaded_beads(data, t["index"]),
                                              loaded_beads(data, t["index"] - 1))
        # the analysis reads back the layer the last strong tap before the probe chose
        layer, why = loaded_layer(data, "gentle")
        last_strong = max(t for t in printed if t < first_gentle)
        assert why == "" and layer.reselected and layer.chosen_at == last_strong - 1
        assert layer.source == "dumped" and layer.n_loaded == printed[last_strong]


def test_gentle_tap_wall_load_follows_the_cell_like_a_wet_rigid_pile(tiny_run, tmp_path,
                                                                     liggghts_bin):
    """During a gentle tap (Gamma = 0.26, the pile never leaves the floor) the pile moves with
    the cell, so the walls carry W(t) = B (1 + a(t)/g), B the buoyant weight: the fluid moves
    with the cell, its pressure gradient follows a(t). Without that co-moving fluid the slope
    would be 1/(1 - rho_w/rho_g) = 1.66. Fitted on the second cycle (the first carries the
    start-up transient of a sine started at full speed): measured 1.05, the lag of the soft
    contacts; accepted 0.9-1.2.
    """
    proto = protocol.read("tiny")
    n = proto.scene.timestep()[1]
    prep = tiny_run / "stages" / "00-prepare" / "seg0000"
    for f in ("end.restart", "cell.stl"):
        (tmp_path / f).write_bytes((prep / f).read_bytes())
    (tmp_path / "dumps").mkdir()
    text = deck.render_taps(proto, 2, 1, 1, "end.restart", [], [])
    text = text.replace("thermo          1000000000", "thermo          19")
    text = text.replace("fix cdrag all addforce 0 0 v_fcell", "fix cdrag all addforce 0 0 v_fcell\n"
                        "thermo_style    custom step atoms v_ke v_fwz v_zcell v_acell")
    (tmp_path / "deck.in").write_text(text)
    subprocess.run([liggghts_bin, "-in", "deck.in", "-log", "log", "-screen", "/dev/null"],
                   cwd=tmp_path, check=True, stdin=subprocess.DEVNULL)
    rows = []
    for f in (ln.split() for ln in open(tmp_path / "log")):
        if len(f) == 6 and f[0].isdigit():
            rows.append([float(v) for v in f])
    r = np.array(rows)
    k = r[:, 0] - r[0, 0]
    second = (k > n + 5) & (k < 2 * n - 5)
    with h5py.File(tiny_run / "run.h5") as h5:
        rad = h5["states/000000/particles/radius"][()]
    b = proto.scene.beads
    lx, ly = proto.scene.cell.window(b)
    # the overburden is modulated like the beads' own weight: W(t) = (B + P Lx Ly)(1 + a/g)
    buoyant = float(np.sum(b.density_kg_m3 * 4 / 3 * math.pi * rad**3)) * 9.80665 * (
        1 - proto.scene.fluid.density_kg_m3 / b.density_kg_m3)
    buoyant += proto.scene.lid_pressure() * lx * ly
    slope = np.polyfit(r[second, 5] / 9.80665, -r[second, 3] / buoyant - 1, 1)[0]
    assert 0.9 < slope < 1.2
