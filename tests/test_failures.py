"""A failed LIGGGHTS run names stage and tap, quotes its log, and keeps what finished."""

from __future__ import annotations

import json

import pytest
from taplab.workflow import protocol
from taplab.workflow.cli import main
from taplab.workflow.errors import DataError, SimulationError
from taplab.workflow.runner import Runner, RunOptions

pytestmark = pytest.mark.liggghts

SMALL = {"cell": {"window_x_diameters": 5.0, "window_y_diameters": 5.0,
                  "fill_height_diameters": 4.0},
         "vibration": {"cycles": 1, "envelope": "hann"}, "relaxation": {"max_s": 2e-3}}


def _proto(**numerics):
    scene = {**SMALL, "numerics": numerics} if numerics else SMALL
    return protocol.from_dict({"scene": scene, "stages": [
        {"kind": "prepare"}, {"kind": "compact", "amplitude_m": 3e-7, "taps": 2}]})


def test_oversized_step_blows_up_and_is_reported(tmp_path, monkeypatch, capsys):
    # 3 Rayleigh times: beads tunnel through each other and leave the box within ~1000 steps
    monkeypatch.setenv("TAPLAB_CACHE", "off")
    with pytest.raises(SimulationError) as err:
        Runner(_proto(dt_fraction=3.0, force_dt=True), tmp_path / "r",
               RunOptions(progress=False)).run()
    text = str(err.value)
    assert "00-prepare" in text and "Lost atoms" in text and "dt_fraction" in text
    assert err.value.log_path and err.value.log_path.endswith("log.liggghts")
    # the same through the command line: exit code 1, no traceback
    bad = tmp_path / "bad.toml"
    bad.write_text('[scene.numerics]\ndt_fraction = 3.0\nforce_dt = true\n'
                   '[scene.cell]\nwindow_x_diameters = 5.0\nwindow_y_diameters = 5.0\n'
                   'fill_height_diameters = 4.0\n[[stages]]\nkind = "prepare"\n')
    assert main(["run", str(bad), "--out", str(tmp_path / "cli"), "--quiet"]) == 1
    err_text = capsys.readouterr().err
    assert "Lost atoms" in err_text and "Traceback" not in err_text


def test_a_damaged_or_missing_restart_is_refused_and_finished_work_kept(tmp_path,
                                                                        monkeypatch):
    # A truncated restart makes LIGGGHTS 3.8 repeat a warning forever (gigabytes of log in
    # minutes), so the checksum recorded when the restart was written is checked first.
    monkeypatch.setenv("TAPLAB_CACHE", "off")
    out = tmp_path / "r"
    proto = _proto()
    Runner(proto, out, RunOptions(progress=False, max_segments=1)).run()
    restart = out / "stages" / "00-prepare" / "seg0000" / "end.restart"
    good = restart.read_bytes()
    restart.write_bytes(good[:200])
    with pytest.raises(DataError, match=r"end\.restart is damaged"):
        Runner(proto, out, RunOptions(progress=False)).run()
    restart.unlink()
    assert main(["run", str(_write(tmp_path, proto)), "--out", str(out), "--quiet"]) == 2
    # the prepared stage is intact and summarised; with the restart back the run completes
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] != "complete" and summary["initial"]["wall_load_N"] > 0
    restart.write_bytes(good)
    assert Runner(proto, out, RunOptions(progress=False)).run()["status"] == "complete"


def _write(tmp_path, proto) -> object:
    """A protocol file equal to ``proto`` (same hash, so it opens the same run directory)."""
    lines = ["[scene.cell]", "window_x_diameters = 5.0", "window_y_diameters = 5.0",
             "fill_height_diameters = 4.0", "[scene.vibration]", "cycles = 1",
             'envelope = "hann"',
             "[scene.relaxation]", "max_s = 2e-3", "[[stages]]", 'kind = "prepare"',
             "[[stages]]", 'kind = "compact"', "amplitude_m = 3e-7", "taps = 2"]
    path = tmp_path / "p.toml"
    path.write_text("\n".join(lines) + "\n")
    assert protocol.read(str(path)).run_hash() == proto.run_hash()
    return path
