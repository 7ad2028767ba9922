"""Atomic writes: a temporary file names its writer, and only a dead writer's file is swept."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from taplab.workflow import store


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_temporary_name_holds_the_writer_pid_and_is_gone_after_the_write(tmp_path):
    target = tmp_path / "summary.json"
    with store.atomic_path(target) as tmp:
        assert f".summary.json.{os.getpid()}." in tmp.name
        tmp.write_text("{}")
    assert target.read_text() == "{}"
    assert not list(tmp_path.glob(f".*{store.PART}"))


def test_a_failed_write_leaves_the_old_version_and_no_temporary(tmp_path):
    target = tmp_path / "run.h5"
    target.write_text("old")
    with pytest.raises(RuntimeError), store.atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("killed")
    assert target.read_text() == "old"
    assert not list(tmp_path.glob(f".*{store.PART}"))


def test_sweep_removes_files_of_dead_writers_only(tmp_path):

    dead, live = _dead_pid(), os.getpid()
    (tmp_path / "stages" / "01-compact").mkdir(parents=True)
    stale = tmp_path / "stages" / "01-compact" / f".states.h5.{dead}.k3j9{store.PART}"
    busy = tmp_path / f".summary.json.{live}.a8x1{store.PART}"
    foreign = tmp_path / f".notes{store.PART}"  # no pid in the name: not ours to judge
    for p in (stale, busy, foreign):
        p.write_text("x")
    removed = store.sweep_stale(tmp_path)
    assert removed == [stale]
    assert not stale.exists() and busy.exists() and foreign.exists()
