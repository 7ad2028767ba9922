"""Replica sets: independent packs of one protocol, side by side, resumable, aggregated.

The LIGGGHTS tests run a ~50-bead pack: two replicas on two cores (``--jobs 2``), once
straight and once SIGKILLed mid-run and resumed; on one rank per replica LIGGGHTS is
deterministic, so the resumed set must agree with the straight one bit for bit. The straight
set is then analysed, fitted (five gentle taps: the six rest states a fit needs) and reported
as a set, through the command line.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from taplab.workflow import protocol, replicas
from taplab.workflow.cli import main
from taplab.workflow.errors import InputError

TOML = """\
name = "pair"
[scene.cell]
window_x_diameters = 4.0
window_y_diameters = 4.0
fill_height_diameters = 3.0
[scene.vibration]
cycles = 1
envelope = "hann"
[scene.relaxation]
max_s = 2e-3
[[stages]]
kind = "prepare"
[[stages]]
kind = "gentle"
taps = 5
restart_every = 1
keep_contacts = "all"
"""


def test_replica_seeds_are_distinct_valid_and_the_first_is_the_protocols():
    base = 15485863
    seeds = [replicas.seed_of(base, k) for k in range(1, 200)]
    assert seeds[0] == base
    assert len(set(seeds)) == len(seeds)
    assert all(10_001 <= s < 2**31 - 1 - 10_000 for s in seeds)
    # the largest allowed protocol seed still maps inside LIGGGHTS' range
    assert 10_001 <= replicas.seed_of(2**31 - 1, 7) < 2**31 - 1


def test_members_differ_only_by_seed_and_name(tmp_path):
    (tmp_path / "p.toml").write_text(TOML)
    proto = protocol.read(str(tmp_path / "p.toml"))
    members = replicas.members(proto, 3)
    assert [lbl for lbl, _ in members] == ["replica=1", "replica=2", "replica=3"]
    assert members[0][1].run_hash() == proto.run_hash()  # replica 1 is the plain run
    assert len({p.run_hash() for _, p in members}) == 3
    for _, p in members:
        assert p.stages[1:] == proto.stages[1:] and p.scene == proto.scene
    assert replicas.replica_of(Path("x/replica=12")) == 12
    assert replicas.replica_of(Path("x/taps=12")) is None


def test_more_ranks_than_cores_are_refused_unless_forced():
    with pytest.raises(InputError, match="--jobs"):
        replicas.check_jobs(3, 1, force=False, cores=2)
    with pytest.raises(InputError, match="--jobs"):
        replicas.check_jobs(2, 2, force=False, cores=2)
    replicas.check_jobs(3, 1, force=True, cores=2)
    replicas.check_jobs(2, 1, force=False, cores=2)


@pytest.mark.parametrize("argv,field", [
    (["--replicas", "0"], "--replicas"), (["--replicas", "2", "--replica", "3"], "--replica"),
    (["--replicas", "2", "--jobs", "0"], "--jobs"),
    (["--replicas", "2", "--jobs", "4096"], "--jobs")])
def test_bad_replica_options_exit_2_naming_the_option(tmp_path, capsys, argv, field):
    (tmp_path / "p.toml").write_text(TOML)
    code = main(["run", str(tmp_path / "p.toml"), "--out", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and field in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()  # refused before anything is written


def _start(toml: Path, out: Path, *extra: str) -> subprocess.Popen:
    env = {**os.environ, "TAPLAB_CACHE": "off"}
    return subprocess.Popen([sys.executable, "-m", "taplab.workflow.cli", "run", str(toml),
                             "--out", str(out), "--quiet", "--replicas", "2", "--jobs", "2",
                             "--force-jobs", *extra],
                            env=env, start_new_session=True, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)


def _states(h5path: Path) -> dict[str, bytes]:
    out: dict[str, bytes] = {}
    with h5py.File(h5path, "r") as h5:
        h5["states"].visititems(lambda name, obj: out.__setitem__(
            name, np.ascontiguousarray(obj[()]).tobytes())
            if isinstance(obj, h5py.Dataset) else None)
    return out


@pytest.fixture(scope="module")
def straight(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("replicas")
    (root / "p.toml").write_text(TOML)
    proc = _start(root / "p.toml", root / "set")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err.decode()
    return root / "set"


@pytest.mark.liggghts
def test_a_replica_set_runs_two_different_packs_side_by_side(straight):
    manifest = json.loads((straight / "replicas.json").read_text())
    assert manifest["replicas"] == 2
    seeds = [m["seed"] for m in manifest["members"]]
    assert seeds[0] == 15485863 and seeds[1] != seeds[0]
    packs = []
    for k in (1, 2):
        run = straight / f"replica={k}"
        s = json.loads((run / "summary.json").read_text())
        assert s["status"] == "complete" and len(s["taps"]) == 5
        params = json.loads((run / "params.json").read_text())
        assert params["stages"][0]["seed"] == seeds[k - 1]
        with h5py.File(run / "run.h5") as h5:
            packs.append(h5["states/000000/particles/position"][()])
    # independent preparations: not one bead in the same place
    assert packs[0].shape == packs[1].shape
    assert np.min(np.linalg.norm(packs[0] - packs[1], axis=1)) > 1e-9


@pytest.mark.liggghts
def test_a_killed_replica_set_resumes_to_identical_results(tmp_path, straight):
    (tmp_path / "p.toml").write_text(TOML)
    out = tmp_path / "set"
    proc = _start(tmp_path / "p.toml", out)
    seg = out / "replica=2" / "stages" / "01-gentle" / "seg0000" / "record.json"
    t0 = time.monotonic()
    while not seg.exists():
        assert proc.poll() is None, proc.stderr.read().decode()
        assert time.monotonic() - t0 < 300
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert not (out / "replica=2" / "stages" / "01-gentle" / "done").exists()
    proc = _start(tmp_path / "p.toml", out)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err.decode()
    for k in (1, 2):
        a = _states(straight / f"replica={k}" / "run.h5")
        b = _states(out / f"replica={k}" / "run.h5")
        assert a.keys() == b.keys() and all(a[key] == b[key] for key in a)


@pytest.mark.liggghts
def test_one_replica_of_a_set_runs_alone_as_a_job_array_task(tmp_path, straight):
    (tmp_path / "p.toml").write_text(TOML)
    out = tmp_path / "set"
    proc = _start(tmp_path / "p.toml", out, "--replica", "2")
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err.decode()
    assert not (out / "replica=1").exists()
    a = _states(straight / "replica=2" / "run.h5")
    b = _states(out / "replica=2" / "run.h5")
    assert a == b


def _taplab(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "TAPLAB_CACHE": "off"}
    return subprocess.run([sys.executable, "-m", "taplab.workflow.cli", *args], env=env,
                          capture_output=True, text=True, timeout=600)


#: The pile is 3 diameters deep: a probe slab of 4 diameters at mid-height, no wall margin.
PROBE = ("--probe-height", "0.5", "--probe-thickness", "4", "--wall-margin", "0")


@pytest.mark.liggghts
def test_a_replica_set_is_analysed_fitted_and_reported_as_a_set(tmp_path, straight):
    out = tmp_path / "set"
    shutil.copytree(straight, out, symlinks=True)  # the straight set stays as it ran
    res = _taplab("analyze", str(out), "--no-figures")
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("analysed 6 rest states") == 2
    assert "mean F over the gentle taps" in res.stdout
    res = _taplab("fit", str(out), *PROBE)
    assert res.returncode == 0, res.stderr
    assert "replica set: 2 packs" in res.stdout
    fit = json.loads((out / "fit.json").read_text())
    assert fit["replicas"] == 2 and [m["replica"] for m in fit["members"]] == [1, 2]
    # each replica's own numbers: the sliding_fraction of its gentle taps in summary.json
    own = []
    for k in (1, 2):
        s = json.loads((out / f"replica={k}" / "summary.json").read_text())
        own.append([t["sliding_fraction"] for t in s["taps"] if t["stage"] == "gentle"])
        assert (out / f"replica={k}" / "fit.json").is_file()
    assert own[0] != own[1]  # two different packs
    assert fit["F_t_w"] == [0, 1, 2, 3, 4] and fit["F_n"] == [2] * 5
    a = np.asarray(own, float)
    assert fit["F_mean"] == pytest.approx(a.mean(axis=0), rel=1e-14, abs=0)
    assert fit["F_sem"] == pytest.approx(a.std(axis=0, ddof=1) / math.sqrt(2), rel=1e-12)
    assert fit["F_avg_mean"] == pytest.approx(a.mean(), rel=1e-14)
    # each pack's controls verdict is carried into the set, and the passing means take only
    # the packs that passed (this protocol has no null tap: its packs are at best unchecked)
    verdicts = {k: json.loads((out / f"replica={k}" / "fit.json").read_text())["controls"]
                ["passed"] for k in (1, 2)}
    assert {m["replica"]: m["controls_passed"] for m in fit["members"]} == verdicts
    assert None in verdicts.values() or False in verdicts.values()
    p = fit["passing"]
    assert sorted(p["replicas"] + p["failed"] + p["unchecked"]) == [1, 2]
    assert p["replicas"] == [] and p["beta_n"] == 0
    # nor does one probe pool them
    assert "fewer than two packs" in fit["pooled_probe"]["message"]
    # every quantity is either averaged or counted as missing, over both packs
    for name in ("phi_s", "alpha", "beta", "x"):
        assert fit[f"{name}_n"] + fit["missing"].get(name, 0) == 2
    for f in fit["figures"]:
        assert (out / f).stat().st_size > 1000
    res = _taplab("report", str(out))
    assert res.returncode == 0, res.stderr
    page = (out / "report.html").read_text()
    assert "Pack-to-pack numbers" in page and "replica=2" in page
    assert page.count('src="data:image/png;base64,') == len(fit["figures"])
