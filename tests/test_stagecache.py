"""The stage cache's claim: runs side by side compute a shared stage once (no LIGGGHTS here;
tests/test_sweep_run.py checks the same on a sweep run through the real one)."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

import pytest
from taplab.workflow import stagecache


def test_a_claimed_stage_is_computed_once_by_runs_side_by_side(tmp_path):
    """Three threads need the same unfinished stage at once: the first claims and computes
    it, the others are told they wait, then fetch what it stored (the same inode: linked)."""
    cache = tmp_path / "cache"
    computed, waited = [], []
    start = threading.Barrier(3)

    def one(k: int) -> None:
        sdir = tmp_path / f"run{k}" / "stage"
        start.wait()
        with stagecache.claim(cache, "k0", lambda: waited.append(k)):
            if not stagecache.fetch(cache, "k0", sdir):
                time.sleep(0.5)  # long enough for both others to find the claim taken
                sdir.mkdir(parents=True)
                (sdir / "end.restart").write_text(f"computed by {k}\n")
                computed.append(k)
                stagecache.store(cache, "k0", sdir)

    threads = [threading.Thread(target=one, args=(k,)) for k in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=30)
    assert len(computed) == 1 and sorted(waited + computed) == [0, 1, 2]
    assert stagecache.has(cache, "k0") and not stagecache.has(cache, "k9")
    assert not stagecache.has(None, "k0")
    inodes = {(tmp_path / f"run{k}" / "stage" / "end.restart").stat().st_ino for k in range(3)}
    assert len(inodes) == 1


def test_a_claim_held_by_a_process_that_dies_passes_to_the_waiter(tmp_path):
    """The lock is the operating system's: the waiter is told it waits while another process
    holds the claim, and gets it once that process is killed (it never released it)."""
    cache = tmp_path / "cache"
    code = ("import sys, time; from pathlib import Path; from taplab.workflow import stagecache\n"
            "with stagecache.claim(Path(sys.argv[1]), 'k1'):\n"
            "    print('held', flush=True)\n"
            "    time.sleep(120)\n")
    holder = subprocess.Popen([sys.executable, "-c", code, str(cache)], stdout=subprocess.PIPE,
                              text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        waited = []

        def kill_the_holder() -> None:
            waited.append(True)
            holder.kill()

        t0 = time.monotonic()
        with stagecache.claim(cache, "k1", kill_the_holder):
            assert not stagecache.fetch(cache, "k1", tmp_path / "stage")  # compute it here
        assert waited == [True] and time.monotonic() - t0 < 30
    finally:
        holder.kill()
        holder.wait(timeout=30)


def test_a_claim_is_released_when_its_block_fails_and_needs_no_writable_cache(tmp_path):
    cache = tmp_path / "cache"
    with pytest.raises(RuntimeError), stagecache.claim(cache, "k2"):
        raise RuntimeError("LIGGGHTS failed")
    waited = []
    with stagecache.claim(cache, "k2", lambda: waited.append(1)):
        pass
    assert waited == []
    # a cache root that cannot be a directory, and no cache at all: the block still runs
    (tmp_path / "plain-file").write_text("")
    ran = []
    with stagecache.claim(tmp_path / "plain-file", "k2"):
        ran.append(1)
    with stagecache.claim(None, "k2"):
        ran.append(2)
    assert ran == [1, 2]


def test_an_interrupted_set_stops_its_waiters(tmp_path):
    """After stop_waiting (Ctrl-C on a set) a run waiting for a claimed stage gives up instead
    of computing the stage once its holder has died."""
    cache = tmp_path / "cache"
    held, release = threading.Event(), threading.Event()

    def hold() -> None:
        with stagecache.claim(cache, "k3"):
            held.set()
            release.wait(30)

    t = threading.Thread(target=hold)
    t.start()
    try:
        assert held.wait(30)
        stagecache.stop_waiting()
        with pytest.raises(KeyboardInterrupt), stagecache.claim(cache, "k3"):
            pass
    finally:
        stagecache.allow_waiting()
        release.set()
        t.join(30)
