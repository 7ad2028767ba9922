"""A tiny campaign run for real: records land, are compared, read back; a SLURM array too."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import slurm_cluster
from taplab.analysis.pipeline import campaign_packs, campaign_report
from taplab.workflow import ledger
from taplab.workflow.cli import main

DATA = Path(__file__).parent / "data" / "campaign"
BATCH = Path(__file__).parents[1] / "benchmarks" / "cluster" / "campaign.slurm"

pytestmark = pytest.mark.liggghts

KILLED_CELL = """
[[cells]]
name = "dt0.2"
protocol = "tiny-aging.toml"
base = "base"
set = { "stages[3:].dt_fraction" = 0.2 }
packs = 2
priority = 3
"""


@pytest.fixture(scope="module")
def campaign(tmp_path_factory, liggghts_bin) -> dict[str, Path]:
    """The tiny campaign's base cell (2 packs side by side), run into a fresh ledger."""
    root = tmp_path_factory.mktemp("campaign")
    # the test file's campaign, with one more knob for the test of a killed run
    (root / "tiny.toml").write_text((DATA / "tiny.toml").read_text() + KILLED_CELL)
    shutil.copy(DATA / "tiny-aging.toml", root / "tiny-aging.toml")
    where = {"file": root / "tiny.toml", "ledger": root / "ledger", "runs": root / "runs"}
    code = main(["campaign", "run", str(where["file"]), "--cell", "base", "--budget", "1h",
                 "--jobs", "2", "--ledger", str(where["ledger"]), "--runs", str(where["runs"])])
    assert code == 0
    return where


def _args(c: dict[str, Path]) -> list[str]:
    return ["--ledger", str(c["ledger"]), "--runs", str(c["runs"])]


def test_finished_packs_leave_records_with_what_lasts(campaign, capsys):
    recs = ledger.read_records(campaign["ledger"], "tiny")
    assert sorted((r.cell, r.pack) for r in recs) == [("base", 1), ("base", 2)]
    r1 = next(r for r in recs if r.pack == 1)
    d = r1.data
    assert d["seed"] == 15485863 and d["n_particles"] == 138 and d["gentle_taps"] == 20
    assert d["liggghts_version"] == "3.8.0" and len(d["stage_keys"]) == 5
    assert d["cost"]["speed"] > 0 and d["cost"]["particle_steps"] > 0
    assert [t["index"] for t in d["taps"]] == sorted(t["index"] for t in d["taps"])
    assert all("phi_com" in t and "quiet" in t for t in d["taps"])
    gentle = [t for t in d["taps"] if t["stage"] == "gentle"]
    assert len(gentle) == 20 and all(t["sliding_fraction"] is not None for t in gentle[1:])
    assert d["controls_passed"] in (True, False)
    assert r1.arrays_path.stat().st_size < 2e6
    # the run's own fit.json and the record's agree
    run_fit = json.loads((campaign["runs"] / "tiny" / "base" / "replica=1" / "fit.json")
                         .read_text())
    assert d["fit"]["beta"] == run_fit["beta"] and d["fit"]["tau"] == run_fit["tau"]


def test_the_speckle_is_computed_again_from_the_records_states(campaign):
    """The float32 displacements keep X (X ~ 1 at decorrelation) to far below its error."""
    (rec,) = [r for r in ledger.read_records(campaign["ledger"], "tiny") if r.pack == 1]
    stored = campaign_packs.speckle_of(rec)
    again = campaign_packs.speckle_again(rec)
    assert np.array_equal(again.tw, stored.tw) and np.array_equal(again.lag, stored.lag)
    np.testing.assert_allclose(again.X, stored.X, rtol=1e-5, atol=1e-9)
    assert np.all(np.abs(again.X - stored.X) < 0.01 * stored.X_err + 1e-9)
    assert again.tau_table()["t_w"] == stored.tau_table()["t_w"]


def test_status_json_has_the_documented_keys(campaign, capsys):
    assert main(["campaign", "status", str(campaign["file"]), "--json", *_args(campaign)]) == 0
    st = json.loads(capsys.readouterr().out)
    base, knob, _ = st["cells"]
    for key in ("name", "packs_wanted", "packs_done", "packs_passing", "n_particles",
                "gentle_taps", "particle_steps_done", "particle_steps_left"):
        assert key in base
    assert (base["packs_wanted"], base["packs_done"], base["particle_steps_left"]) == (2, 2, 0)
    assert (knob["name"], knob["packs_done"]) == ("dt0.3", 0) and knob["particle_steps_left"] > 0
    assert [c["name"] for c in st["cells"]] == ["base", "dt0.3", "dt0.2"]
    for r in st["records"]:
        assert set(r) >= {"cell", "pack", "seed", "commit", "n_particles", "gentle_taps",
                          "controls_passed"}
    assert main(["campaign", "status", str(campaign["file"]), *_args(campaign)]) == 0
    assert "dt0.3" in capsys.readouterr().out


def test_a_pack_run_again_gives_the_same_record_and_a_changed_one_is_kept_apart(campaign,
                                                                                 capsys):
    args = ["campaign", "run", str(campaign["file"]), "--cell", "base", "--pack", "2",
            "--budget", "10m", *_args(campaign)]
    assert main(args) == 0
    assert "record same" in capsys.readouterr().out
    path = next(r.path for r in ledger.read_records(campaign["ledger"], "tiny") if r.pack == 2)
    original = path.read_text()
    data = json.loads(original)
    data["digest"] = "0" * 64  # as if the first record had other physics
    path.write_text(json.dumps(data))
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "record differs" in out and path.name in out
    recs = [r for r in ledger.read_records(campaign["ledger"], "tiny") if r.pack == 2]
    assert sorted(r.duplicate for r in recs) == [False, True]
    assert main(["campaign", "status", str(campaign["file"]), *_args(campaign)]) == 0
    assert "differ from the first" in capsys.readouterr().out
    # the second record's physics is the first's real one: it shares the arrays file (named by
    # that digest) rather than writing a copy
    first, second = sorted(recs, key=lambda r: r.duplicate)
    assert second.arrays_path == first.arrays_path
    second.path.unlink()  # leave the ledger as the other tests expect it
    path.write_text(original)


def test_a_pack_the_budget_cannot_hold_is_not_started(campaign, capsys):
    assert main(["campaign", "run", str(campaign["file"]), "--budget", "1s",
                 *_args(campaign)]) == 0
    out = capsys.readouterr().out
    assert "tiny/dt0.3/pack=1: not started: estimated" in out
    assert "tiny/dt0.2/pack=1: not started: estimated" in out
    assert "0 pack(s) recorded" in out
    assert not (campaign["runs"] / "tiny" / "dt0.3").exists()


@pytest.mark.slurm
def test_a_job_array_runs_a_cell_and_the_report_reads_its_records(campaign, tmp_path,
                                                                  capsys):
    """Two array tasks of the shipped batch script: the knob's two packs, on a real SLURM."""
    why = slurm_cluster.missing()
    if why:
        pytest.skip(why)
    with slurm_cluster.cluster(tmp_path / "slurm") as env:
        env.update(CAMPAIGN=str(campaign["file"]), CELL="dt0.3",
                   LEDGER=str(campaign["ledger"]), RUNS=str(campaign["runs"]),
                   TAPLAB=str(Path(sys.executable).with_name("taplab")))
        job = subprocess.run(["sbatch", "--parsable", "--array=1-2", "--chdir", str(tmp_path),
                              "--output", str(tmp_path / "task-%a.out"), str(BATCH)],
                             env=env, check=True, capture_output=True, text=True).stdout.strip()
        slurm_cluster.wait_for(env, job, timeout=600)
    logs = "".join(p.read_text() for p in sorted(tmp_path.glob("task-*.out")))
    recs = ledger.read_records(campaign["ledger"], "tiny")
    assert sorted((r.cell, r.pack) for r in recs if r.cell == "dt0.3") == [
        ("dt0.3", 1), ("dt0.3", 2)], logs
    out = campaign_report.write_report(str(campaign["file"]), campaign["ledger"],
                                       tmp_path / "report")
    cells = {c["name"]: c for c in out["json"]["cells"]}
    assert (cells["base"]["n_packs"], cells["dt0.3"]["n_packs"]) == (2, 2)
    paired = next(p for p in out["json"]["paired"] if p["cell"] == "dt0.3")
    assert paired["base"] == "base"
    # the knob changes the probe only: its cost is the probe's, at about half the steps
    assert 0.3 < paired["cost_ratio"] < 0.7
    assert (tmp_path / "report" / "report.html").stat().st_size > 10_000


def test_a_killed_campaign_run_keeps_what_finished_and_resumes(campaign, capsys):
    """SIGKILL while the second pack runs: the first pack's record stays whole, the second
    pack resumes from its run directory and is recorded by the next run."""
    cmd = [str(Path(sys.executable).with_name("taplab")), "campaign", "run",
           str(campaign["file"]), "--cell", "dt0.2", "--jobs", "1", "--budget", "1h",
           *_args(campaign)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    seg = campaign["runs"] / "tiny" / "dt0.2" / "replica=2" / "stages"
    try:
        for line in proc.stdout:
            if "dt0.2/pack=2: starting" in line:
                break
        # kill once pack 2 has finished a segment of its own (its stage 3 or 4)
        for _ in range(600):
            if any(seg.glob("0[34]-*/seg*/record.json")):
                break
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    kept = {p: p.stat().st_mtime_ns for p in seg.glob("*/seg*/record.json")}
    assert kept
    recs = [r for r in ledger.read_records(campaign["ledger"], "tiny") if r.cell == "dt0.2"]
    assert [r.pack for r in recs] == [1]
    recs[0].arrays()  # whole: its arrays match the digest the JSON holds
    assert not [p for p in campaign["ledger"].rglob("*") if p.name.startswith(".")]
    assert main(["campaign", "run", str(campaign["file"]), "--cell", "dt0.2", "--budget",
                 "1h", *_args(campaign)]) == 0
    out = capsys.readouterr().out
    assert "1 pack(s) to run" in out and "dt0.2/pack=2: record new" in out
    assert "dt0.2/pack=1" not in out.split("pack(s) to run", 1)[1]
    # the finished segments were not computed again
    assert {p: p.stat().st_mtime_ns for p in kept} == kept
