"""``taplab analyze SET``: every replica of a set analysed, and its pack-to-pack yield fraction.

Each replica is analysed as one run (:func:`~taplab.analysis.pipeline.analyze.analyze_run`:
its ``run.h5``, ``summary.json`` and figures); the set's mean yield fraction over the gentle
taps is then printed with its pack-to-pack error. The set's numbers are written by
``taplab fit SET`` (:mod:`taplab.analysis.pipeline.fit_replicas`). A sweep run with
``--replicas`` has a replica set per member: each is analysed in turn.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from taplab.analysis import replica_stats as rs
from taplab.analysis.pipeline.analyze import AnalyzeOptions, analyze_each
from taplab.analysis.pipeline.fit import fmt
from taplab.analysis.pipeline.packs import read_pack
from taplab.workflow import replicas, sweeps
from taplab.workflow.errors import InputError, TaplabError


def analyze_replica_set(root: str | Path, options: AnalyzeOptions | None = None,
                        progress: Callable[[str], None] | None = None) -> dict[str, dict]:
    """Analyse every replica of a set; returns their results by directory.

    Every replica is tried; the first failure is raised once all have been.

    Raises
    ------
    InputError
        When ``root`` is not a replica set or holds no replica run yet.
    """
    root = Path(root)
    say = progress or (lambda _line: None)
    if not replicas.is_set(root):
        raise InputError("RUN", str(root), "a replica set (a directory holding replicas.json)")
    dirs = replicas.runs(root)
    if not dirs:
        raise InputError("RUN", str(root), "a replica set with at least one replica run")
    out, failed = analyze_each(dirs, options, say)
    F = []
    for d in dirs:
        try:
            F.append(read_pack(d).F_avg)
        except TaplabError:
            F.append(None)
    s = rs.spread(F)
    say(f"replica set {root}: mean F over the gentle taps = {fmt(s.mean, 4)} ± "
        f"{fmt(s.sem, 2)} (sem over {s.n} of {len(dirs)} packs); `taplab fit {root}` "
        "writes the set's numbers")
    if failed:
        raise failed[0]
    return out


def analyze_replica_sweep(root: str | Path, options: AnalyzeOptions | None = None,
                          progress: Callable[[str], None] | None = None) -> dict[str, dict]:
    """Analyse every replica of every replica set of a sweep (first failure raised last)."""
    say = progress or (lambda _line: None)
    sets = sweeps.replica_sets(Path(root))
    if not sets:
        raise InputError("RUN", str(root), "a sweep directory holding replica sets")
    out: dict[str, dict] = {}
    failed: list[TaplabError] = []
    for member in sets:
        say(f"=== {member}")
        try:
            out.update(analyze_replica_set(member, options, lambda line: say("  " + line)))
        except TaplabError as exc:
            failed.append(exc)
    if failed:
        raise failed[0]
    return out
