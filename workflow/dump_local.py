"""Streaming reader of ``dump local`` files of ``compute pair/gran/local`` and ``wall/gran/local``.

:func:`iter_local` is a generator that holds one snapshot in memory at a time. Each snapshot's
columns are named from its ``ITEM: ENTRIES`` header (``c_ID[k]`` is column k of the compute,
whose layout the keywords give, see :mod:`taplab.workflow.dump_columns`), so a dump of some of
the compute's columns, in any order, is read right. The data are then checked for what a wrong
layout or a wrong kind would break (:func:`check_local`): ids that are not ids, a force that is
not the sum of its normal and tangential parts, a wall dump read as pairs or the reverse.
"""

from __future__ import annotations

import itertools
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from taplab.workflow.dump_columns import (
    PAIR_KEYWORDS,
    ComputeLayout,
    Field,
    compute_layout,
    fixed_width,
    header_columns,
    parse_keywords,
)
from taplab.workflow.dump_text import (
    Lines,
    Snapshot,
    TruncatedDumpError,
    fail,
    parse_block,
    read_head,
)
from taplab.workflow.errors import DataError, InputError

__all__ = ["TruncatedDumpError", "check_local", "iter_local", "read_local"]

#: Relative tolerance of ``force = force_normal + force_tangential`` (and of the torques): the
#: default ``%g`` of LIGGGHTS prints 6 digits, so a sum of printed values is exact to ~1e-5.
SUM_TOLERANCE = 1e-4


@dataclass(frozen=True)
class _Plan:
    """How the columns of one header map onto the fields of one kind."""

    layout: ComputeLayout
    take: tuple[tuple[Field, tuple[int, ...]], ...]   # field, dumped columns
    missing: tuple[str, ...]                           # keywords not (fully) dumped
    sources: dict[str, str]


def _plans(keys: tuple[str, ...], names: Sequence[str], history_size: int | None,
           path: str, index: int, line: int) -> dict[str, _Plan]:
    """Map the dumped columns onto the pair and the wall layout of ``keys``."""
    try:
        head = header_columns(names)
    except ValueError as exc:
        raise fail(path, index, line, str(exc)) from None
    n_cols = len(names)
    if head.compute is None:
        dumped = list(range(n_cols))  # fixed layout: the whole array in LIGGGHTS' order
        where = {c: c for c in dumped}
    else:
        where = {c: j for j, c in enumerate(head.columns) if c is not None}
        dumped = sorted(where)
    fixed = fixed_width(keys)
    if history_size is None:
        hist = 3
        if "history" in keys:
            if dumped != list(range(len(dumped))):
                raise fail(path, index, line,
                           f"the width of history cannot be inferred: the dump holds {len(dumped)}"
                           f" of the compute's columns, not all of them; give the history size")
            hist = len(dumped) - fixed
            if hist < 1:
                raise fail(path, index, line,
                           f"{len(dumped)} columns leave {hist} for history with keywords "
                           f"{','.join(keys)} ({fixed} columns without history)")
    else:
        hist = history_size
    plans = {}
    for kind in ("pair", "wall"):
        try:
            lay = compute_layout(keys, kind, hist)
        except InputError as exc:
            raise fail(path, index, line, str(exc)) from None
        if head.compute is None and n_cols != lay.width:
            raise fail(path, index, line,
                       f"{n_cols} columns in the header but keywords {','.join(keys)} of compute "
                       f"{kind}/gran/local give {lay.width}" + _history_note(keys, hist))
        beyond = [c for c in dumped if c >= lay.width]
        if beyond:
            raise fail(path, index, line,
                       f"column c_{head.compute}[{beyond[0] + 1}] is beyond the {lay.width} "
                       f"columns that keywords {','.join(keys)} give"
                       + _history_note(keys, hist) + "; the keywords are not the compute's")
        take = []
        sources = {}
        for f in lay.fields:
            if all(c in where for c in f.columns):
                cols = tuple(where[c] for c in f.columns)
                take.append((f, cols))
                sources[f.name] = " ".join(names[j] for j in cols)
        missing = tuple(k for k in keys if not all(c in where for c in lay.columns_of(k)))
        plans[kind] = _Plan(lay, tuple(take), missing, sources)
    return plans


def _history_note(keys: Sequence[str], hist: int) -> str:
    return f" (with {hist} history values)" if "history" in keys else ""


def _extract(block: np.ndarray, plan: _Plan) -> dict[str, np.ndarray]:
    cols: dict[str, np.ndarray] = {}
    for f, idx in plan.take:
        if len(idx) == 1:
            part = block[:, idx[0]]
        elif idx == tuple(range(idx[0], idx[0] + len(idx))):
            part = block[:, idx[0]:idx[0] + len(idx)]
        else:
            part = block[:, list(idx)]
        if f.dtype == "i":
            part = np.rint(part).astype(np.int64)
        elif f.dtype == "b":
            part = part != 0
        else:
            part = np.ascontiguousarray(part)
        cols[f.name] = part
    return cols


# --------------------------------------------------------------------------- kind and checks


def _ids(block: np.ndarray, plan: _Plan) -> tuple[np.ndarray, str] | None:
    """The three raw id columns (n, 3) and their header names, or None without ``id``."""
    if "id" in plan.missing or "id" not in plan.layout.keywords:
        return None
    idx = [j for f, cols in plan.take if f.keyword == "id" for j in cols]
    names = " ".join(plan.sources[f.name] for f, _ in plan.take if f.keyword == "id")
    return block[:, idx], names


def _id_verdict(ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row: could it be a pair contact, could it be a wall contact (from the id columns)."""
    integral = np.all(np.isfinite(ids) & (ids == np.rint(ids)) & (np.abs(ids) < 2.0 ** 53), 1)
    a, b, c = ids.T
    pair = integral & (a >= 1) & (b >= 1) & ((c == 0) | (c == 1)) & (a != b)
    wall = integral & (a >= 0) & (b >= 0) & (c >= 1)
    return pair, wall


def _describe_ids(ids: np.ndarray) -> str:
    a, b, c = ids.T
    return (f"first id column {_span(a)}, second {_span(b)}, third {_span(c)}")


def _span(x: np.ndarray) -> str:
    lo, hi = np.min(x), np.max(x)
    return f"{lo:.6g}" if lo == hi else f"{lo:.6g}..{hi:.6g}"


def detect_kind(block: np.ndarray, plan: _Plan, path: str, index: int, first_line: int,
                wanted: str) -> str | None:
    """``"pair"`` or ``"wall"`` from the id columns of a block; None when they cannot tell.

    Pair contacts have two particle ids (>= 1, distinct) and a periodic flag (0 or 1); wall
    contacts a 0-based mesh index, a triangle id and a particle id (>= 1). ``wanted`` is the
    kind asked for (``"auto"`` for none): a block that is clearly the other kind is an error.
    """
    got = _ids(block, plan)
    if got is None or not len(got[0]):
        return None
    ids, names = got
    pair, wall = _id_verdict(ids)
    if pair.all() and not wall.all():
        found = "pair"
    elif wall.all() and not pair.all():
        found = "wall"
    elif pair.all():
        return None if wanted == "auto" else wanted  # every row fits both (one periodic pair)
    else:  # some rows fit neither kind, or the rows mix the two
        ok = pair if wanted == "pair" else wall if wanted == "wall" else pair | wall
        if ok.all():
            ok = pair if pair.sum() >= wall.sum() else wall
        bad = int(np.flatnonzero(~ok)[0])
        raise fail(path, index, first_line + bad,
                   f"field id ({names}): {', '.join(f'{v:.6g}' for v in ids[bad])} are not the "
                   f"ids of a {'pair or wall' if wanted == 'auto' else wanted} contact (pair: "
                   "two particle ids >= 1 and a periodic flag 0 or 1; wall: mesh index, "
                   "triangle id, particle id >= 1); the keywords given are not those of the "
                   "compute that wrote this file, or its rows mix pair and wall contacts")
    if wanted not in ("auto", found):
        other = ("a particle id in the third id column, a mesh index in the first"
                 if found == "wall" else "a periodic flag (0 or 1) in the third id column")
        raise fail(path, index, first_line,
                   f"this is a {found} contact dump ({_describe_ids(ids)}: {other}), "
                   f"read as {wanted} contacts; give the kind {found} (or auto)")
    return found


def check_local(snap: Snapshot, tolerance: float = SUM_TOLERANCE) -> None:
    """Check the columns of a contact snapshot against what LIGGGHTS writes.

    ``force`` must equal ``force_normal + force_tangential`` and ``torque`` the sum of its
    parts (LIGGGHTS computes the parts from the total), within ``tolerance`` of the
    magnitudes; a pair appears once in a snapshot. These fail when the keywords given are not
    the compute's (columns shifted or absorbed into ``history``).

    Raises
    ------
    DataError
        Naming the file, snapshot, line and field of the first offending row.
    """
    c = snap.columns
    for total, parts in (("force", ("force_normal", "force_tangential")),
                         ("torque", ("torque_normal", "torque_tangential"))):
        if total in c and all(p in c for p in parts):
            a, b = (c[p] for p in parts)
            scale = tolerance * (np.abs(a) + np.abs(b)).sum(1)
            bad = ~(np.abs(c[total] - a - b) <= scale[:, None])  # NaN is bad too
            if bad.any():
                rows = np.flatnonzero(bad.any(1))
                k = int(rows[0])
                raise DataError(
                    f"{snap.where(k, total)}: {total} is not {parts[0]} + {parts[1]} "
                    f"({_vec(c[total][k])} against {_vec(a[k])} + {_vec(b[k])}, "
                    f"{len(rows)} of {len(snap)} rows): the keywords given are not those of the "
                    "compute that wrote this file")
    for name in ("overlap", "history", "force_normal"):
        if name in c and not np.isfinite(c[name]).all():
            bad = np.flatnonzero(~np.all(np.isfinite(c[name].reshape(len(snap), -1)), 1))
            raise DataError(f"{snap.where(int(bad[0]), name)}: not a finite number")
    if snap.kind == "pair" and "id_i" in c and len(snap) > 1:
        lo = np.minimum(c["id_i"], c["id_j"])
        hi = np.maximum(c["id_i"], c["id_j"])
        key = lo * (int(hi.max()) + 1) + hi
        ordered = np.sort(key)
        if (ordered[1:] == ordered[:-1]).any():
            order = np.argsort(key, kind="stable")
            dup = np.flatnonzero(key[order][1:] == key[order][:-1])
            k = int(order[dup[0] + 1])
            raise DataError(
                f"{snap.where(k, 'id_i')}: the pair {lo[k]}-{hi[k]} appears twice in this "
                f"snapshot (also line {snap.line_of(int(order[dup[0]]))}); ids printed with "
                "too few digits (%g above 999999) or not ids")


def _vec(v: np.ndarray) -> str:
    return "(" + " ".join(f"{x:.6g}" for x in np.atleast_1d(v)) + ")"


# --------------------------------------------------------------------------- readers


def iter_local(path: str | os.PathLike[str], keywords: Iterable[str] = PAIR_KEYWORDS,
               kind: str = "pair", history_size: int | None = 3, check: bool = True
               ) -> Iterator[Snapshot]:
    """Yield the snapshots of a ``dump local`` of a pair/gran/local or wall/gran/local compute.

    Parameters
    ----------
    path
        Dump file, plain or gzipped (``.gz``).
    keywords
        Keywords of the compute that wrote the file (any order). The dump may hold any of the
        compute's columns in any order: its ``ITEM: ENTRIES`` names (``c_ID[k]``) say which.
        Names that are not ``c_ID[k]`` mean the whole array in LIGGGHTS' order.
    kind
        ``"pair"`` (pair/gran/local), ``"wall"`` (wall/gran/local) or ``"auto"`` (from the id
        columns: see :func:`detect_kind`). A dump that is clearly the other kind is an error.
    history_size
        Width of ``history``: 3 for ``tangential history`` (taplab's model); models with
        rolling friction or cohesion keep more. ``None`` infers it from a dump that holds
        every column of the compute.
    check
        Run :func:`check_local` on every snapshot.

    Yields
    ------
    Snapshot
        ``kind`` set (``""`` for an empty snapshot of a kind not known yet). Columns for pairs:
        ``pos_i, pos_j`` (n, 3), ``vel_i, vel_j``; ``id_i, id_j`` int64, ``periodic`` bool;
        ``force, force_normal, force_tangential, torque, torque_normal, torque_tangential``
        (n, 3); ``history`` (n, h); ``contact_area``; ``overlap`` (from ``delta``);
        ``contact_point`` (n, 3); ``ms_id_i, ms_id_j``; ``heat_flux``. For walls:
        ``pos_contact, pos_particle``, ``vel_wall, vel_particle``, ``id_mesh, id_triangle,
        id_particle``, ``ms_id_particle``, the rest as for pairs. Only the dumped ones.

    Raises
    ------
    TruncatedDumpError
        The file ends inside a snapshot (after the complete ones were yielded).
    DataError
        A malformed snapshot, columns that do not fit the keywords, data that fail the
        checks; the message names the file, the snapshot index, the line and the field.
    """
    keys = parse_keywords(keywords)
    if kind not in ("pair", "wall", "auto"):
        raise InputError("kind", kind, "one of pair, wall, auto")
    if history_size is not None and "history" in keys and int(history_size) < 1:
        raise InputError("history_size", history_size, ">= 1 (or None to infer it)")
    path = os.fspath(path)
    src = Lines(path)
    plans: dict[str, _Plan] = {}
    names: list[str] | None = None
    found = None if kind == "auto" else kind
    decided = kind != "auto" and not check
    try:
        for index in itertools.count():
            head = read_head(src, index)
            if head is None:
                return
            if head.names != names:
                plans = _plans(keys, head.names, history_size, path, index, head.header_line)
                names = head.names
            block = parse_block(src, head.n_rows, len(head.names))
            first = head.header_line + 1
            if not decided and head.n_rows:
                seen = detect_kind(block, plans[found or "pair"], path, index, first,
                                   found or "auto")
                if seen is not None:
                    found = seen
                    decided = not check
            use = found or "pair"
            snap = Snapshot(path, index, head.timestep, head.box, _extract(block, plans[use]),
                            head.n_rows, head.periodic, head.triclinic, first,
                            found or "", plans[use].sources, plans[use].missing)
            if check and head.n_rows:
                check_local(snap)
            yield snap
    finally:
        src.close()


def read_local(path: str | os.PathLike[str], keywords: Iterable[str] = PAIR_KEYWORDS,
               kind: str = "pair", index: int = -1, history_size: int | None = 3) -> Snapshot:
    """Return one snapshot of a local dump (the last by default), streaming through the rest.

    See :func:`iter_local` for the parameters.
    """
    return pick(iter_local(path, keywords, kind, history_size), path, index)


def pick(snaps: Iterator[Snapshot], path: str | os.PathLike[str], index: int) -> Snapshot:
    """Snapshot ``index`` of a stream (negative: the last); DataError if there is none."""
    last = None
    for snap in snaps:
        if snap.index == index:
            return snap
        last = snap
    if last is None or index >= 0:
        raise DataError(f"{os.fspath(path)}: no snapshot {index} (file holds "
                        f"{0 if last is None else last.index + 1})")
    return last
