"""A killed run resumes to the same results; finished, foreign and busy directories are answered.

The run is a real ``taplab run`` subprocess on a ~110-bead pack, SIGKILLed (with its LIGGGHTS
child) while a tap segment is being computed, then resumed. On one MPI rank LIGGGHTS is
deterministic and a resumed run goes through the very restart files an uninterrupted run
writes, so every number must agree bit for bit: no tolerance.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import h5py
import numpy as np
import pytest
from taplab.workflow import protocol, rundir
from taplab.workflow.cli import main
from taplab.workflow.errors import InputError
from taplab.workflow.layout import RunLayout
from taplab.workflow.runner import Runner, RunOptions

TOML = """\
[scene.cell]
window_x_diameters = 5.0
window_y_diameters = 5.0
fill_height_diameters = 4.0
[scene.vibration]
cycles = 1
envelope = "hann"  # one smooth cycle: the cheapest tap that starts and ends at rest
[scene.relaxation]
max_s = 2e-3
[[stages]]
kind = "prepare"
[[stages]]
kind = "compact"
amplitude_m = 3e-7
taps = {taps}
restart_every = 1
keep_contacts = "all"
"""

STAGE = Path("stages") / "01-compact"


def _write(path: Path, taps: int = 4) -> Path:
    path.write_text(TOML.format(taps=taps))
    return path


def _wait_for(cond, proc: subprocess.Popen, what: str, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while not cond():
        if proc.poll() is not None:
            raise AssertionError(f"taplab run ended (code {proc.returncode}) before {what}")
        if time.monotonic() - t0 > timeout:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.05)


def _mtimes(root: Path) -> dict[str, int]:
    return {str(p.relative_to(root)): p.stat().st_mtime_ns for p in root.rglob("*")
            if p.is_file() and p.name != "lock"}


def _states(h5path: Path) -> dict[str, dict[str, bytes]]:
    """Every dataset of every kept state, as raw bytes (for bit-for-bit comparison)."""
    out: dict[str, dict[str, bytes]] = {}
    with h5py.File(h5path, "r") as h5:
        for key in h5["states"]:
            grp = h5["states"][key]
            data: dict[str, bytes] = {}
            grp.visititems(lambda name, obj, data=data: data.__setitem__(
                name, np.ascontiguousarray(obj[()]).tobytes())
                if isinstance(obj, h5py.Dataset) else None)
            out[key] = data
    return out


@pytest.fixture(scope="module")
def straight(tmp_path_factory) -> tuple[dict, Path]:
    """The protocol run without interruption: (summary, run directory)."""
    root = tmp_path_factory.mktemp("straight")
    proto = protocol.read(str(_write(root / "p.toml")))
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TAPLAB_CACHE", "off")
        summary = Runner(proto, root / "run", RunOptions(progress=False)).run()
    return summary, root / "run"


def _start(toml: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "TAPLAB_CACHE": "off"}
    return subprocess.Popen([sys.executable, "-m", "taplab.workflow.cli", "run", str(toml),
                             "--out", str(out), "--quiet"], env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def _kill(proc: subprocess.Popen) -> None:
    """SIGKILL the run and its LIGGGHTS child (its whole session)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)


@pytest.mark.liggghts
def test_killed_run_resumes_to_identical_results(tmp_path, monkeypatch, capsys, straight):
    monkeypatch.setenv("TAPLAB_CACHE", "off")  # both runs must compute every stage
    toml = _write(tmp_path / "p.toml")
    proto = protocol.read(str(toml))
    out = tmp_path / "killed"
    proc = _start(toml, out)
    try:
        _wait_for(lambda: (out / STAGE / "seg0000" / "record.json").exists(), proc,
                  "the first tap segment finished")
        # while the first process holds the run, a second one is refused with its pid
        assert rundir.holder(RunLayout(out)) == proc.pid
        assert main(["run", str(toml), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert f"another taplab process (pid {proc.pid})" in err and "Traceback" not in err
        # kill inside the LIGGGHTS process of a later segment: its directory is half-written
        _wait_for(lambda: any((out / STAGE / f"seg{j:04d}" / "log.liggghts").exists()
                              for j in (1, 2)), proc, "a later segment started")
    finally:
        _kill(proc)
    assert proc.returncode == -signal.SIGKILL
    # the lock file survives the kill, but nobody holds it any more
    assert (out / "lock").exists() and rundir.holder(RunLayout(out)) is None
    # what the killed run left is readable: the last complete summary and run.h5
    left = json.loads((out / "summary.json").read_text())
    assert left["status"] == "running" and len(left["taps"]) >= 1
    with h5py.File(out / "run.h5", "r") as h5:
        assert len(h5["taps/index"]) == len(left["taps"])
    finished = [p for p in sorted((out / STAGE).glob("seg*")) if (p / "record.json").exists()]
    before = {p.name: (p / "record.json").stat().st_mtime_ns for p in finished}
    assert before, "no finished segment survived the kill"

    resumed = Runner(proto, out, RunOptions(progress=False)).run()
    reference, ref_dir = straight
    assert resumed["status"] == reference["status"] == "complete"
    # finished segments were kept, not recomputed
    for p in finished:
        assert (p / "record.json").stat().st_mtime_ns == before[p.name]
    assert resumed["taps"] == reference["taps"]
    assert resumed["initial"] == reference["initial"]
    a, b = _states(out / "run.h5"), _states(ref_dir / "run.h5")
    assert sorted(a) == sorted(b) == [f"{t:06d}" for t in range(5)]
    for key in a:
        assert a[key] == b[key], f"state {key} differs between resumed and uninterrupted runs"
        assert "particles/position" in a[key] and "pairs/force" in a[key]

    # a finished directory is answered from its summary: nothing is rewritten or rerun
    stamps = _mtimes(out)
    assert main(["run", str(toml), "--out", str(out), "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["status"] == "complete"
    assert _mtimes(out) == stamps

    # a damaged summary.json is derived data: rebuilt from the segment records, no rerun
    good = (out / "summary.json").read_text()
    (out / "summary.json").write_text(good[: len(good) // 2])
    assert main(["run", str(toml), "--out", str(out), "--quiet"]) == 0
    capsys.readouterr()
    assert json.loads((out / "summary.json").read_text())["taps"] == reference["taps"]
    stamps = _mtimes(out)
    # a damaged record or params.json is refused naming the file, and nothing is rerun
    for damaged in (out / STAGE / "seg0001" / "record.json", out / "params.json"):
        keep = damaged.read_text()
        damaged.write_text(keep[:50])
        (out / "summary.json").write_text("")
        assert main(["run", str(toml), "--out", str(out), "--quiet"]) == 2
        err = capsys.readouterr().err
        assert str(damaged) in err and "Traceback" not in err
        damaged.write_text(keep)
        (out / "summary.json").write_text(good)
    # nothing was rerun: every LIGGGHTS product is the one of the first run
    products = ("log.liggghts", "end.restart", "states.h5")
    assert {k: v for k, v in _mtimes(out).items() if k.endswith(products)} == \
        {k: v for k, v in stamps.items() if k.endswith(products)}
    stamps = _mtimes(out)

    # other parameters in the same directory: refused, naming the differing key
    other = _write(tmp_path / "other.toml", taps=5)
    assert main(["run", str(other), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "stages[1].taps" in err and "Traceback" not in err
    with pytest.raises(InputError) as exc:
        Runner(protocol.read(str(other)), out, RunOptions(progress=False)).run()
    assert exc.value.field == "--out" and "stages[1].taps" in exc.value.allowed
    assert _mtimes(out) == stamps


@pytest.mark.liggghts
def test_killed_at_random_moments_again_and_again(tmp_path, straight):
    """Kills that land anywhere (LIGGGHTS, parsing, writing outputs) never change the result.

    Four kills at seeded random delays, each followed by a resume that is killed in turn; a
    last resume finishes. After every kill the outputs left behind must be readable.
    """
    rng = random.Random(4)
    toml = _write(tmp_path / "p.toml")
    out = tmp_path / "run"
    for _ in range(4):
        proc = _start(toml, out)
        time.sleep(rng.uniform(1.0, 5.0))  # startup is ~1 s, a segment ~2 s
        _kill(proc)
        if proc.returncode == 0:
            break
        if (out / "summary.json").exists():
            json.loads((out / "summary.json").read_text())
        if (out / "run.h5").exists():
            with h5py.File(out / "run.h5", "r") as h5:
                assert "taps" in h5
    proc = _start(toml, out)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 0, err.decode()
    reference, ref_dir = straight
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "complete" and summary["taps"] == reference["taps"]
    assert _states(out / "run.h5") == _states(ref_dir / "run.h5")


WRITER = textwrap.dedent("""
    import sys, h5py, numpy as np
    from taplab.workflow import store
    root = sys.argv[1]
    k = 0
    while True:
        # sizes change with k, so a torn file could not pass for a complete one
        n = 20000 + 997 * (k % 50)
        with store.atomic_path(root + "/run.h5") as tmp, h5py.File(tmp, "w") as h5:
            h5.attrs["version"] = k
            store.put(h5, "taps/value", np.full(n, k, dtype=np.int64), "1")
        store.write_json_atomic(root + "/summary.json", {"version": k, "taps": [k] * (n // 10)})
        if k == 0:
            print("ready", flush=True)
        k += 1
""")


def test_kill_during_writes_leaves_a_complete_version(tmp_path):
    """SIGKILL a process that rewrites run.h5 and summary.json in a loop, at random moments.

    Each time the file must open and be exactly one complete version (every value equal to
    the version number, the length that version wrote).
    """
    rng = random.Random(8)
    versions = []
    for _ in range(6):
        proc = subprocess.Popen([sys.executable, "-c", WRITER, str(tmp_path)],
                                stdout=subprocess.PIPE, text=True)
        assert proc.stdout is not None and proc.stdout.readline().strip() == "ready"
        time.sleep(rng.uniform(0.0, 0.4))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        with h5py.File(tmp_path / "run.h5", "r") as h5:
            k = int(h5.attrs["version"])
            v = h5["taps/value"][()]
            assert h5["taps/value"].attrs["units"] == "1"
        assert len(v) == 20000 + 997 * (k % 50) and np.all(v == k)
        s = json.loads((tmp_path / "summary.json").read_text())
        assert s["taps"] == [s["version"]] * len(s["taps"])
        assert len(s["taps"]) == (20000 + 997 * (s["version"] % 50)) // 10
        # summary.json is written after run.h5: it is the same version or the one before
        assert s["version"] in (k, k - 1)
        versions.append(k)
    assert max(versions) > 0  # the kills did land in the middle of the loop


def test_lock_taken_on_a_file_its_last_holder_removed_still_excludes(tmp_path, monkeypatch):
    """The holder before us unlinks the lock file between our open() and our flock().

    A lock on that orphaned file would exclude nobody: a third process creates a new file
    and runs too. The interleaving is forced by unlinking inside the first flock call.
    """
    import fcntl

    from taplab.workflow.errors import ConfigError

    proto = protocol.from_dict({"stages": [{"kind": "prepare"}]})
    first = rundir.RunDir(tmp_path / "run", proto)
    real_flock, calls = fcntl.flock, []

    def flock(fd, op):
        if op & fcntl.LOCK_EX and not calls:
            calls.append(op)
            first.layout.lock.unlink()  # the previous holder finishing, just now
        return real_flock(fd, op)

    monkeypatch.setattr(rundir.fcntl, "flock", flock)
    with first.locked():
        assert calls and first.layout.lock.read_text() == str(os.getpid())
        with pytest.raises(ConfigError, match="another taplab process"), \
                rundir.RunDir(tmp_path / "run", proto).locked():
            pass
    assert not first.layout.lock.exists()
