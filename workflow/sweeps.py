"""Sweep directories: the run directories ``taplab run`` makes for a protocol with a ``sweep``.

A protocol with ``sweep = { "stages[1].taps" = [0, 20, 120] }`` runs into ``OUT/taps=0``,
``OUT/taps=20`` and ``OUT/taps=120``. ``taplab analyze OUT`` and ``taplab fit OUT`` take the
parent and work on every member, so that the paper's figures over several phi_s (Figs. 1 and
3) come from one command. With ``--replicas N`` every member is a replica set
(:func:`replica_sets`).
"""

from __future__ import annotations

import math
from pathlib import Path

from taplab.workflow import replicas
from taplab.workflow.layout import PARAMS


def is_run(path: Path) -> bool:
    """True if ``path`` is one run directory (it holds ``params.json``)."""
    return (Path(path) / PARAMS).is_file()


def members(root: Path) -> list[Path]:
    """The run directories of a sweep directory, ordered by their swept value.

    Parameters
    ----------
    root
        A directory whose subdirectories are run directories named ``KEY=VALUE``.

    Returns
    -------
    list of Path
        Empty if ``root`` is itself a run directory or holds no run directory. Numeric values
        sort as numbers (``taps=5`` before ``taps=40``), others as text after them.
    """
    root = Path(root)
    if is_run(root) or not root.is_dir():
        return []
    found = [p for p in root.iterdir() if p.is_dir() and is_run(p)]
    return sorted(found, key=_order)


def replica_sets(root: Path) -> list[Path]:
    """The replica sets of a sweep run with ``--replicas``, ordered by their swept value.

    ``taplab run P --replicas N`` of a protocol with a sweep makes ``OUT/KEY=VALUE/`` replica
    sets (:mod:`taplab.workflow.replicas`), each holding ``replica=1`` ... ``replica=N``.
    Empty if ``root`` is itself a run or a replica set.
    """
    root = Path(root)
    if is_run(root) or replicas.is_set(root) or not root.is_dir():
        return []
    found = [p for p in root.iterdir() if p.is_dir() and replicas.is_set(p)]
    return sorted(found, key=_order)


def label(path: Path) -> str:
    """The swept value of a member, e.g. ``"taps=20"`` (its directory name)."""
    return Path(path).name


def _order(path: Path) -> tuple[int, float, str]:
    value = path.name.rpartition("=")[2]
    try:
        x = float(value)
    except ValueError:
        return (1, 0.0, path.name)
    return (0, x if math.isfinite(x) else math.inf, path.name)
