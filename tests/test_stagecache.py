"""The stage cache's claim: runs side by side compute a shared stage once (no LIGGGHTS here;
tests/test_sweep_run.py checks the same on a sweep run through the real one)."""

from __future__ import annotations

import subprocess
import sys
import threading
import time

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
    inodes = {(tmp_path / f"run{k}" / "stage" / "end.restart").stat().st_ino for k in range(3)}
    assert len(inodes) == 1


def test_a_claim_left_by_a_dead_holder_is_free(tmp_path):
    """The lock is the operating system's: a holder that died holds nothing, so the next run
    claims at once and, finding no stored stage, computes it itself."""
    cache = tmp_path / "cache"
    code = ("import sys, os; from pathlib import Path; from taplab.workflow import stagecache\n"
            "with stagecache.claim(Path(sys.argv[1]), 'k1'):\n"
            "    os._exit(0)\n")
    subprocess.run([sys.executable, "-c", code, str(cache)], check=True, timeout=60)
    waited = []
    with stagecache.claim(cache, "k1", lambda: waited.append(1)):
        assert not stagecache.fetch(cache, "k1", tmp_path / "stage")
    assert waited == []
    with stagecache.claim(None, "k1"):  # no cache: nothing to claim
        pass
