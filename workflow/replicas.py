"""Replicas: independent packs of one protocol, run side by side.

A granular pack is chaotic: two packs prepared alike differ in every observable by a
pack-to-pack scatter that one pack cannot measure. A replica set runs the same protocol on N
packs that differ only in their preparation seed, into ``OUT/replica=1`` ... ``OUT/replica=N``
(each an ordinary run directory: resumable, stage-cached), with J LIGGGHTS processes at a time.
Replica 1 uses the protocol's own seed, so it is the plain run of the protocol (and shares its
stage cache); the others' seeds are derived from it and recorded in ``OUT/replicas.json``.

Independent packs on independent cores use every core at LIGGGHTS' single-rank speed, where
MPI on one small window spends its time on ghost atoms (``benchmarks/bench_replicas.py``).
"""

from __future__ import annotations

import dataclasses
import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

from taplab.workflow import stagecache, store
from taplab.workflow.errors import InputError
from taplab.workflow.layout import PARAMS
from taplab.workflow.progress import TapBar
from taplab.workflow.protocol import Prepare, Protocol, TapStage

KEY = "replica"
MANIFEST = "replicas.json"

#: LIGGGHTS wants prime seeds above 10000 (the deck takes the next prime); keep room for it.
_SEED_LO, _SEED_HI = 10_001, 2**31 - 1 - 10_000
#: Stride between replicas' seeds: a large prime, so nearby protocol seeds do not collide.
_STRIDE = 104_729_029


def seed_of(base_seed: int, replica: int) -> int:
    """The preparation seed of replica ``replica`` (1-based); replica 1 keeps ``base_seed``."""
    if replica < 1:
        raise InputError("--replica", replica, "an integer >= 1")
    if replica == 1:
        return base_seed
    span = _SEED_HI - _SEED_LO
    return _SEED_LO + (base_seed - _SEED_LO + (replica - 1) * _STRIDE) % span


def label(replica: int) -> str:
    """Directory name of a replica: ``replica=K``."""
    return f"{KEY}={replica}"


def replica_of(path: Path) -> int | None:
    """K of a directory named ``replica=K``, else None."""
    key, sep, value = Path(path).name.partition("=")
    if not sep or key != KEY or not value.isdigit():
        return None
    return int(value)


def members(proto: Protocol, n: int) -> list[tuple[str, Protocol]]:
    """(label, protocol) of each of ``n`` replicas: the same protocol, its own seed."""
    if n < 1:
        raise InputError("--replicas", n, "an integer >= 1")
    prep = proto.stages[0]
    assert isinstance(prep, Prepare)
    out = []
    for k in range(1, n + 1):
        stages = [dataclasses.replace(prep, seed=seed_of(prep.seed, k)), *proto.stages[1:]]
        out.append((label(k), dataclasses.replace(proto, name=f"{proto.name}[{label(k)}]",
                                                  stages=stages)))
    return out


def write_manifest(root: Path, proto: Protocol, n: int) -> dict[str, Any]:
    """Record the set (``OUT/replicas.json``): how many, and each replica's seed and hash."""
    prep = proto.stages[0]
    entries = [{"replica": k, "seed": p.stages[0].seed, "run_hash": p.run_hash(),
                "dir": lbl} for k, (lbl, p) in enumerate(members(proto, n), start=1)]
    doc = {"replicas": n, "protocol": proto.name, "base_seed": getattr(prep, "seed", None),
           "members": entries}
    root.mkdir(parents=True, exist_ok=True)
    store.write_json_atomic(root / MANIFEST, doc)
    return doc


def read_manifest(root: Path) -> dict[str, Any] | None:
    """The manifest of a replica set, or None if ``root`` is not one."""
    path = Path(root) / MANIFEST
    return store.read_json(path) if path.is_file() else None


def is_set(root: Path) -> bool:
    """True if ``root`` is a replica set (it holds ``replicas.json``)."""
    return (Path(root) / MANIFEST).is_file()


def runs(root: Path) -> list[Path]:
    """The replica run directories of a set that exist, by replica number.

    A job array may not have run every replica yet (or ``--replica K`` ran only some):
    only the ``replica=K`` subdirectories holding a run's parameters are listed.
    """
    root = Path(root)
    if not root.is_dir():
        return []
    found = [(k, p) for p in root.iterdir()
             if p.is_dir() and (k := replica_of(p)) is not None and (p / PARAMS).is_file()]
    return [p for _, p in sorted(found)]


def usable_cores() -> int:
    """The cores this process may run on (its affinity: a batch job's share, not the node's)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # no affinity on this platform
        return os.cpu_count() or 1


def check_jobs(jobs: int, np_ranks: int, force: bool, cores: int | None = None) -> None:
    """Refuse more LIGGGHTS ranks than cores (an oversubscribed core runs each rank slower)."""
    if jobs < 1:
        raise InputError("--jobs", jobs, "an integer >= 1")
    cores = cores or usable_cores()
    if jobs * np_ranks > cores and not force:
        raise InputError("--jobs", jobs, f"<= {max(1, cores // np_ranks)} with --np "
                         f"{np_ranks} on {cores} cores (--jobs x --np ranks <= cores; "
                         "--force-jobs to oversubscribe)")


def planned_taps(proto: Protocol) -> int:
    return sum(s.taps for s in proto.stages if isinstance(s, TapStage))


class SetProgress:
    """One display for a whole set: taps done over taps planned, summed over the runs, which
    report from their own threads."""

    def __init__(self, total: int, enabled: bool = True):
        self._lock = threading.Lock()
        self._bar = TapBar(total, enabled)

    def add(self, n: int) -> None:
        with self._lock:
            self._bar.update(n)

    def note(self, text: str) -> None:
        """A line above the bar (or on its own without one), unless the display is off."""
        with self._lock:
            self._bar.write(text)

    def close(self) -> None:
        self._bar.close()


def run_set(runs: Sequence[tuple[Path, Protocol]], run_one: Callable[..., dict[str, Any]],
            jobs: int, progress: bool = True) -> list[dict[str, Any]]:
    """Run every (directory, protocol), ``jobs`` at a time; summaries in the given order.

    Parameters
    ----------
    runs
        Run directories and their protocols.
    run_one
        ``run_one(proto, out, on_tap, on_note)`` runs one protocol into ``out`` (resuming
        what is finished) and returns its summary; ``on_tap(n)`` is to be called as taps
        finish, ``on_note(text)`` with what the run has to say (shown above the set's bar).
    jobs
        Runs at a time (each one LIGGGHTS process, of its own ``--np`` ranks).
    progress
        Show one progress bar for the set.

    The first failure is raised after the runs under way have ended (the finished ones are
    kept, and a rerun resumes the rest).
    """
    bar = SetProgress(sum(planned_taps(p) for _, p in runs), progress)

    def one(out: Path, proto: Protocol) -> dict[str, Any]:
        count = [0]

        def on_tap(n: int) -> None:
            count[0] += n
            bar.add(n)

        summary = run_one(proto, out, on_tap, bar.note)
        bar.add(max(0, planned_taps(proto) - count[0]))  # finished before, or stopped early
        return summary

    stagecache.allow_waiting()
    try:
        with ThreadPoolExecutor(max_workers=jobs) as pool:
            futures = [pool.submit(one, out, proto) for out, proto in runs]
            results, first_error = [], None
            for fut in futures:
                try:
                    results.append(fut.result())
                except BaseException as exc:  # re-raised once the others have ended
                    if isinstance(exc, KeyboardInterrupt):
                        # start nothing more: no queued run, no wait for a claimed stage
                        stagecache.stop_waiting()
                        for later in futures:
                            later.cancel()
                    first_error = first_error or exc
                    results.append({})
    finally:
        bar.close()
    if first_error is not None:
        raise first_error
    return results
