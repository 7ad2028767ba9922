"""RunData, the one reader of a run directory, and the rebuild of its derived files."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import h5py
import numpy as np
import pytest
from taplab.workflow import derived, store
from taplab.workflow.cli import main
from taplab.workflow.errors import DataError, InputError
from taplab.workflow.layout import RunLayout
from taplab.workflow.rundata import RunData


def _run(root: Path, stages: list[tuple[str, float, int]], kept: list[int],
         params: dict | None = None) -> Path:
    """A run.h5 with the tap table of ``stages`` ((name, amplitude, taps)) and ``kept`` states."""
    root.mkdir(parents=True, exist_ok=True)
    if params is not None:
        store.write_json_atomic(root / "params.json", params)
    names, amps = [], []
    for name, amp, n in stages:
        names += [name] * n
        amps += [amp] * n
    with h5py.File(root / "run.h5", "w") as h5:
        t = h5.create_group("taps")
        store.put(t, "index", np.arange(1, len(names) + 1), "1")
        store.put(t, "stage", names, "1")
        store.put(t, "amplitude_m", amps, "m")
        for tap in kept:
            g = h5.create_group(f"states/{tap:06d}")
            g.attrs.update(tap=tap, stage=names[tap - 1] if tap else "prepare")
            store.put(g, "particles/id", np.arange(1, 4), "1")
    return root


def test_probing_stage_is_the_weakest_positive_amplitude_with_kept_states(tmp_path):
    # compact 300 nm, gentle 50 nm, reset 300 nm, then null taps (amplitude 0) kept too:
    # the null taps are never the probing stage, whatever they keep
    run = _run(tmp_path / "a", [("compact", 3e-7, 3), ("gentle", 5e-8, 4), ("reset", 3e-7, 2),
                                ("null", 0.0, 3)], kept=[0, 3, 4, 5, 6, 7, 9, 10, 11, 12])
    with RunData(run) as r:
        assert r.probing_stage() == "gentle"
        assert r.stage_amplitude("gentle") == 5e-8
        assert r.stage_amplitude("null") is None
    # the weakest stage without a kept state is not it: the next weakest that has states
    run = _run(tmp_path / "b", [("compact", 3e-7, 3), ("gentle", 5e-8, 4), ("reset", 2e-7, 2)],
               kept=[0, 3, 8, 9])
    with RunData(run) as r:
        assert r.probing_stage() == "reset"
    # a tie goes to the stage with more kept states, then to the one kept first
    run = _run(tmp_path / "c", [("compact", 5e-8, 3), ("gentle", 5e-8, 4)],
               kept=[1, 4, 5, 6])
    with RunData(run) as r:
        assert r.probing_stage() == "gentle"
    run = _run(tmp_path / "d", [("compact", 5e-8, 3), ("gentle", 5e-8, 4)], kept=[1, 2, 4, 5])
    with RunData(run) as r:
        assert r.probing_stage() == "compact"
    # only null taps kept: there is no probing stage
    run = _run(tmp_path / "e", [("compact", 3e-7, 1), ("null", 0.0, 3)], kept=[2, 3, 4])
    with RunData(run) as r:
        assert r.probing_stage() is None


def test_scene_facts_come_from_the_parameters(tmp_path):
    d = 45e-6
    params = {"scene": {"beads": {"diameter_m": d, "youngs_modulus_pa": 1e7,
                                  "youngs_modulus_real_pa": 6.3e10, "poisson_ratio": 0.25,
                                  "friction": 0.5},
                        "cell": {"window_x_diameters": 5, "window_y_m": 4 * d,
                                 "fill_height_diameters": 10, "walls": ["bottom", "y_lo",
                                                                        "y_hi"]}}}
    run = _run(tmp_path / "a", [("gentle", 5e-8, 2)], kept=[0, 1, 2], params=params)
    with RunData(run) as r:
        assert r.material_params() == (1e7, 0.25, 0.5)
        assert r.youngs_moduli() == (1e7, 6.3e10)
        assert r.periodic() == (True, False)  # no x walls recorded: periodic in x
        assert r.window_size() == (pytest.approx(5 * d), pytest.approx(4 * d))
        assert r.fill_height() == pytest.approx(10 * d)
        np.testing.assert_allclose(r.periods(), [5 * d, np.inf, np.inf])
        assert r.window().periodic_x and not r.window().periodic_y
        assert r.walls() == ("bottom", "y_lo", "y_hi")
        assert r.kept_taps() == [0, 1, 2] and r.state(2).stage == "gentle"
        with pytest.raises(DataError, match="no such kept state"):
            r.state(7)
    # periodic flags win over walls; without either, the scene's defaults (x periodic)
    params["scene"]["cell"].update(periodic_x=False, periodic_y=True)
    store.write_json_atomic(run / "params.json", params)
    with RunData(run) as r:
        assert r.periodic() == (False, True)
    del params["scene"]["beads"]["friction"]
    store.write_json_atomic(run / "params.json", params)
    with RunData(run) as r, pytest.raises(InputError, match=r"scene\.beads"):
        r.material_params()


def test_fit_json_is_read_when_there_and_a_damaged_one_says_so(tmp_path):
    run = RunData(_run(tmp_path / "run", [("gentle", 5e-8, 3)], [0, 1]))
    assert run.fit_json() == {}
    store.write_json_atomic(run.layout.fit, {"alpha": {"value": 0.8}})
    assert run.fit_json() == {"alpha": {"value": 0.8}}
    run.layout.fit.write_text("[1, 2]")
    with pytest.raises(DataError, match="no JSON object"):
        run.fit_json()
    run.layout.fit.write_text("{cut")
    with pytest.raises(DataError, match="rerun taplab fit"):
        run.fit_json()


def test_a_damaged_run_h5_without_segments_says_so(tmp_path):
    run = _run(tmp_path / "a", [("gentle", 5e-8, 2)], kept=[0], params={})
    data = (run / "run.h5").read_bytes()
    (run / "run.h5").write_bytes(data[: len(data) // 2])
    with pytest.raises(DataError, match=r"cannot open as HDF5.*none to rebuild it from"):
        RunData(run).kept_taps()
    (run / "run.h5").unlink()
    with pytest.raises(InputError, match="run it first"):
        RunData(run).kept_taps()


def _cut(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


@pytest.fixture
def tiny_copy(tiny_run: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "tiny"
    shutil.copytree(tiny_run, dst)  # with stages/: run.h5 links to their states.h5
    return dst


def _states(path: Path) -> dict[str, np.ndarray]:
    with h5py.File(path, "r") as h5:
        return {k: h5["states"][k]["particles/position"][()] for k in h5["states"]}


@pytest.mark.liggghts
def test_taplab_run_rebuilds_a_damaged_run_h5_and_summary(tiny_copy, capsys):
    ref_summary = json.loads((tiny_copy / "summary.json").read_text())
    ref_states = _states(tiny_copy / "run.h5")
    layout = RunLayout(tiny_copy)
    assert derived.damaged(layout) == set()
    _cut(tiny_copy / "run.h5")
    assert derived.damaged(layout) == {"run.h5"}
    # a finished run: nothing reruns, run.h5 is rebuilt from the segments
    assert main(["run", "tiny", "--out", str(tiny_copy), "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "complete"
    assert derived.damaged(layout) == set()
    assert _states(tiny_copy / "run.h5").keys() == ref_states.keys()
    for key, pos in _states(tiny_copy / "run.h5").items():
        np.testing.assert_array_equal(pos, ref_states[key])
    with h5py.File(tiny_copy / "run.h5", "r") as h5:
        assert h5["taps/index"][()].tolist() == [t["index"] for t in ref_summary["taps"]]
    # both gone: both rebuilt, the summary as it was
    (tiny_copy / "run.h5").unlink()
    (tiny_copy / "summary.json").write_text("{")
    assert main(["run", "tiny", "--out", str(tiny_copy), "--quiet"]) == 0
    capsys.readouterr()
    assert json.loads((tiny_copy / "summary.json").read_text()) == ref_summary


@pytest.mark.liggghts
def test_analyze_rebuilds_a_damaged_run_h5_and_says_what_was_lost(tiny_copy, capsys):
    assert main(["analyze", str(tiny_copy), "--no-figures"]) == 0
    first = capsys.readouterr().out
    assert "rebuilt" not in first
    with h5py.File(tiny_copy / "run.h5", "r") as h5:
        F = h5["taps/sliding_fraction"][()]
        assert "analysis" in h5
    _cut(tiny_copy / "run.h5")
    assert main(["analyze", str(tiny_copy), "--no-figures"]) == 0
    out = capsys.readouterr().out
    assert "run.h5 could not be read" in out and "rebuilt from the segments" in out
    assert "/analysis and /fit" in out and "rerun taplab analyze and taplab fit" in out
    with h5py.File(tiny_copy / "run.h5", "r") as h5:
        # the analysis is recomputed on the rebuilt file: the same yield fractions
        np.testing.assert_array_equal(h5["taps/sliding_fraction"][()], F)
    # report and fit read it too: a missing run.h5 is rebuilt, the report says so
    (tiny_copy / "run.h5").unlink()
    assert main(["report", str(tiny_copy), "--no-scenes"]) == 0
    capsys.readouterr()
    page = (tiny_copy / "report.html").read_text()
    assert "run.h5 was missing: rebuilt from the segments" in page
