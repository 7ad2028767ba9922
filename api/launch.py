"""Running a protocol from Python: :func:`run`, what ``taplab run`` does, opened afterwards."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from taplab.runs import Run
from taplab.sets import RunSet
from taplab.sets import open as open_path
from taplab.workflow import replicas as rep
from taplab.workflow.errors import ConfigError, InputError
from taplab.workflow.protocol import read_variants
from taplab.workflow.runner import RunOptions, run_file


def _count(name: str, value: Any, allowed: str = "an integer >= 1", lo: int = 1,
           hi: int | None = None) -> int:
    if (isinstance(value, bool) or not isinstance(value, int) or value < lo
            or (hi is not None and value > hi)):
        raise InputError(name, value, allowed)
    return value


def run(protocol: str | os.PathLike[str], out: str | os.PathLike[str] | None = None,
        np: int = 1, replicas: int = 1, jobs: int | None = None, member: str | None = None,
        *, replica: int | None = None, binary: str | None = None, progress: bool = False,
        force_jobs: bool = False) -> Run | RunSet:
    """Run a protocol as ``taplab run`` does, and open what it wrote.

    A finished run is not redone and an interrupted one resumes (run directories are keyed
    by the hash of every input); stages shared with earlier runs come from the stage cache.

    Parameters
    ----------
    protocol
        The name of a shipped protocol (``taplab protocols`` lists them) or a ``.toml`` file.
    out
        The run directory (of a sweep or a replica set: the directory of its members);
        default ``runs/NAME-HASH``, relative to the working directory.
    np
        MPI ranks of each LIGGGHTS process.
    replicas
        Independent packs of the protocol (of each member of a sweep), run side by side.
    jobs
        LIGGGHTS processes at a time (default: as many as the cores hold at ``np`` ranks).
    member
        Run only this member of the protocol's sweep (its label, e.g. ``"taps=20"``).
    replica
        Run only pack ``replica`` of each replica set (a task of a job array).
    binary
        The LIGGGHTS binary (default ``$TAPLAB_LIGGGHTS``, else ``liggghts``).
    progress
        Show the tap counter on stderr.
    force_jobs
        Allow more LIGGGHTS ranks than cores.

    Returns
    -------
    Run or RunSet
        The run, or the replica set or sweep (with ``member``: that member), opened.

    Raises
    ------
    InputError
        For a bad argument (named, with what is allowed) or a bad protocol file.
    SimulationError
        When LIGGGHTS fails (the message names the stage and tap and quotes its log).
    """
    if isinstance(protocol, bool) or not isinstance(protocol, str | os.PathLike):
        raise InputError("protocol", protocol, "a shipped protocol's name or a .toml file")
    if out is not None and (isinstance(out, bool) or not isinstance(out, str | os.PathLike)):
        raise InputError("out", out, "None or a directory (str or os.PathLike)")
    _count("np", np)
    _count("replicas", replicas)
    if jobs is not None:
        _count("jobs", jobs, "None or an integer >= 1")
    if replica is not None:
        _count("replica", replica, f"None or an integer in [1, {replicas}] (replicas="
               f"{replicas})", hi=replicas)
    cores = rep.usable_cores()
    if not force_jobs and np * (jobs or 1) > cores:
        name, value = ("np", np) if np > cores else ("jobs", jobs)
        raise InputError(name, value, f"jobs x np <= {cores}, the cores this process may "
                         "use (force_jobs=True to oversubscribe)")
    try:
        found = read_variants(os.fspath(protocol))
    except ConfigError as exc:
        raise InputError("protocol", os.fspath(protocol), "a shipped protocol's name or a "
                         f"protocol file ({exc})") from None
    labels = [label for label, _ in found]
    if member is not None and member not in labels:
        raise InputError("member", member, "a label of the protocol's sweep: "
                         + (", ".join(labels) if labels != [""] else "it has no sweep"))
    options = RunOptions(np=np, binary=binary, progress=progress)
    done = run_file(os.fspath(protocol), Path(out) if out is not None else None, options,
                    replicas=replicas, jobs=jobs, only=replica, force_jobs=force_jobs,
                    member=member)
    top = done[0][0]
    if replicas > 1:
        top = top.parent  # OUT[/LABEL]/replica=K
    if labels != [""] and member is None:
        top = top.parent  # OUT/LABEL
    return open_path(top)
