"""A sweep through the real LIGGGHTS: run, analyze and fit on the sweep's directory."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

pytestmark = pytest.mark.liggghts

# the tiny scene with 0 or 2 strong taps, then 6 gentle ones all kept: 7 states in the
# probing stage, one more than a fit needs (aging.MIN_STATES)
SWEEP = """
name = "tiny-sweep"
sweep = { "stages[1].taps" = [0, 2] }
[scene.cell]
window_x_diameters = 5.0
window_y_diameters = 5.0
fill_height_diameters = 5.0
[scene.vibration]
cycles = 2
[scene.relaxation]
max_s = 8e-3
[[stages]]
kind = "prepare"
seed = 15485863
[[stages]]
kind = "compact"
amplitude_m = 300e-9
taps = 2
[[stages]]
kind = "gentle"
amplitude_m = 50e-9
taps = 6
keep_particles = "all"
keep_contacts = "all"
"""


def test_sweep_runs_share_the_pack_and_fit_together(tmp_path, liggghts_bin, monkeypatch,
                                                    capsys):
    from taplab.analysis import aging
    from taplab.workflow.cli import main

    monkeypatch.setenv("TAPLAB_CACHE", str(tmp_path / "cache"))  # empty: nothing prepared
    proto = tmp_path / "sweep.toml"
    proto.write_text(SWEEP)
    out = tmp_path / "sweep"
    # the members side by side: the one preparation they share is computed by one of them
    # while the other waits (it says so), then links it
    assert main(["run", str(proto), "--out", str(out), "--jobs", "2", "--force-jobs",
                 "--liggghts", liggghts_bin]) == 0
    err = capsys.readouterr().err
    assert err.count("stage 0 (prepare): another run is computing it; waiting") == 1, err
    assert err.count("stage 0 (prepare) reused from the stage cache") == 1, err
    runs = [out / "taps=0", out / "taps=2"]
    restart = [run / "stages" / "00-prepare" / "seg0000" / "end.restart" for run in runs]
    assert restart[0].stat().st_ino == restart[1].stat().st_ino  # one file, linked twice
    assert restart[0].stat().st_nlink == 3  # and the cache's entry
    packs = []
    for run, n_strong in zip(runs, (0, 2), strict=True):
        s = json.loads((run / "summary.json").read_text())
        assert s["status"] == "complete"
        assert [t["stage"] for t in s["taps"]] == ["compact"] * n_strong + ["gentle"] * 6
        with h5py.File(run / "run.h5") as h5:
            p = h5["states/000000/particles"]
            packs.append(p["position"][()][np.argsort(p["id"][()])])
    # one prepared pack serves both (the stage cache): the same beads at the same places
    np.testing.assert_array_equal(packs[0], packs[1])

    assert main(["analyze", str(out), "--no-figures"]) == 0
    for run in runs:
        s = json.loads((run / "summary.json").read_text())
        assert all(t["sliding_fraction"] is not None for t in s["taps"] if t["index"] > 1)

    # 7 kept states per member: each gets a fit.json, with or without a measured tau (a
    # 140-bead pile may decorrelate within one tap)
    assert main(["fit", str(out)]) == 0
    fit = json.loads((out / "fit.json").read_text())
    # both members are fitted (7 kept states each): the checks below run on two rows
    assert sorted(r["label"] for r in fit["members"]) == ["taps=0", "taps=2"]
    assert fit["not_fitted"] == []
    for r in fit["members"]:
        member = json.loads((out / r["label"] / "fit.json").read_text())
        assert r["phi_s"] == member["phi_s"]
        # phi_s is the pack's when the gentle taps start: the prepared pack's without strong
        # taps, else the one after the last strong tap
        s = json.loads((out / r["label"] / "summary.json").read_text())
        strong = [t for t in s["taps"] if t["stage"] == "compact"]
        expected = strong[-1]["phi_bulk"] if strong else s["initial"]["phi_bulk"]
        assert r["phi_s"] == pytest.approx(expected, rel=1e-12)
        # and by the other two gauges, from the same rest state
        for gauge in ("phi_surface", "phi_com"):
            expected = strong[-1][gauge] if strong else s["initial"][gauge]
            assert member["phi_s_by_gauge"][gauge] == pytest.approx(expected, rel=1e-12)
        assert r["n_rest_states"] == 7 >= aging.MIN_STATES
    assert (out / "figures" / "fit_exponents.png").is_file()

    # one member alone, as a task of a job array over the sweep: into the sweep's directory
    # layout, every stage from the cache the sweep filled, the same states bit for bit
    alone = tmp_path / "alone"
    assert main(["run", str(proto), "--out", str(alone), "--quiet", "--member", "taps=2",
                 "--liggghts", liggghts_bin]) == 0
    assert sorted(p.name for p in alone.iterdir()) == ["taps=2"]
    with h5py.File(alone / "taps=2" / "run.h5") as a, h5py.File(out / "taps=2" / "run.h5") as b:
        for key in a["states"]:
            np.testing.assert_array_equal(a[f"states/{key}/particles/position"][()],
                                          b[f"states/{key}/particles/position"][()])


def test_an_unknown_sweep_member_exits_2_naming_the_labels(tmp_path, capsys):
    from taplab.workflow.cli import main

    proto = tmp_path / "sweep.toml"
    proto.write_text(SWEEP)
    assert main(["run", str(proto), "--out", str(tmp_path / "o"), "--member", "taps=5"]) == 2
    err = capsys.readouterr().err
    assert "--member" in err and "taps=5" in err and "taps=0, taps=2" in err
    assert "Traceback" not in err and not (tmp_path / "o").exists()
