"""Streaming reader of ``dump custom`` (and ``dump atom``) files of LIGGGHTS.

Columns are named from the ``ITEM: ATOMS`` header: ``x y z`` become ``position`` (n, 3),
``vx vy vz`` ``velocity``, ``fx fy fz`` ``force``, ``omegax..z`` ``omega``, ``tqx..z``
``torque``; ``id`` is int64, ``type`` int32, ``mol`` int64; every other column keeps its name.
A ``diameter`` column without a ``radius`` column also gives ``radius``.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterator

import numpy as np
from taplab.workflow.dump_local import pick
from taplab.workflow.dump_text import Lines, Snapshot, fail, parse_block, read_head

#: Per-atom vectors whose components are gathered into one (n, 3) array.
_VECTORS: dict[str, tuple[str, str, str]] = {
    "position": ("x", "y", "z"),
    "velocity": ("vx", "vy", "vz"),
    "force": ("fx", "fy", "fz"),
    "omega": ("omegax", "omegay", "omegaz"),
    "torque": ("tqx", "tqy", "tqz"),
}
_INTEGER_COLUMNS: dict[str, type] = {"id": np.int64, "type": np.int32, "mol": np.int64}


def iter_custom(path: str | os.PathLike[str]) -> Iterator[Snapshot]:
    """Yield the snapshots of a ``dump custom`` (or ``dump atom``) file.

    Raises
    ------
    TruncatedDumpError
        The file ends inside a snapshot (after the complete ones were yielded).
    DataError
        Malformed snapshot; names the file, the snapshot index and the line.
    """
    path = os.fspath(path)
    src = Lines(path)
    try:
        for index in itertools.count():
            head = read_head(src, index, "ATOMS")
            if head is None:
                return
            if not head.names:
                raise fail(path, index, head.header_line, "no column names after 'ITEM: ATOMS'")
            block = parse_block(src, head.n_rows, len(head.names))
            cols = _custom_columns(block, head.names)
            if "id" in cols and len(block):
                raw = block[:, head.names.index("id")]
                bad = np.flatnonzero(raw != np.rint(raw))
                if len(bad):
                    raise fail(path, index, head.header_line + 1 + int(bad[0]),
                               f"field id: {raw[bad[0]]:.6g} is not an atom id")
            yield Snapshot(path, index, head.timestep, head.box, cols, head.n_rows,
                           head.periodic, head.triclinic, head.header_line + 1, "atoms",
                           {n: n for n in head.names})
    finally:
        src.close()


def _custom_columns(block: np.ndarray, names: list[str]) -> dict[str, np.ndarray]:
    where = {name: k for k, name in enumerate(names)}
    cols: dict[str, np.ndarray] = {}
    used: set[str] = set()
    for vec, parts in _VECTORS.items():
        if all(p in where for p in parts):
            cols[vec] = np.ascontiguousarray(block[:, [where[p] for p in parts]])
            used.update(parts)
    for name, k in where.items():
        if name in used:
            continue
        col = block[:, k]
        if name in _INTEGER_COLUMNS:
            col = np.rint(col).astype(_INTEGER_COLUMNS[name])
        else:
            col = np.ascontiguousarray(col)
        cols[name] = col
    if "diameter" in cols and "radius" not in cols:
        cols["radius"] = 0.5 * cols["diameter"]
    return cols


def read_custom(path: str | os.PathLike[str], index: int = -1) -> Snapshot:
    """Return one snapshot of a custom dump (the last by default)."""
    return pick(iter_custom(path), path, index)
