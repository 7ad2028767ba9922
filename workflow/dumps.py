"""Streaming readers for LIGGGHTS text dumps: contact computes (``dump local``), ``dump custom``.

Both readers are generators that hold one snapshot in memory at a time, so a dump of any
length is read with memory bounded by its largest snapshot. Files ending in ``.gz`` are read
through gzip. The numeric block of a snapshot is parsed by one vectorised call (pandas' C
tokenizer, or ``np.fromstring``); only when that fails is the block re-read line by line to
name the offending line.

Column layout of ``compute pair/gran/local`` and ``compute wall/gran/local``
----------------------------------------------------------------------------
The compute writes its values in a fixed internal order, whatever the order of the keywords
in the command (LIGGGHTS 3.8 ``compute_pair_gran_local.cpp``, checked on dumps of the
Debian build, see ``tests/data/README.md``)::

    pos (6), vel (6), id (3), force (3), force_normal (3), force_tangential (3),
    torque (3), history (model dependent; 3 for tangential history), contactArea (1),
    delta (1), heatFlux (1)

The names in the ``ITEM: ENTRIES`` header (``c_ID[k]``) are whatever the deck wrote and are
not used to name columns; only their count is checked against the keywords. The width of
``history`` is inferred from that count when it is not given.

Units are those of the run (taplab runs are SI: m, N, m/s).
"""

from __future__ import annotations

import gzip
import io
import itertools
import os
import warnings
import zlib
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from taplab.workflow.errors import DataError, InputError

#: Keywords of the pair compute that taplab decks request (any order gives the same layout).
PAIR_KEYWORDS: tuple[str, ...] = (
    "pos", "id", "force", "force_normal", "force_tangential", "history", "delta",
)
#: Keywords of the wall compute that taplab decks request.
WALL_KEYWORDS: tuple[str, ...] = PAIR_KEYWORDS

#: LIGGGHTS' internal output order of the contact computes and the width of each keyword
#: (``None``: model dependent, inferred from the column count).
_ORDER: tuple[tuple[str, int | None], ...] = (
    ("pos", 6), ("vel", 6), ("id", 3), ("force", 3), ("force_normal", 3),
    ("force_tangential", 3), ("torque", 3), ("history", None), ("contactArea", 1),
    ("delta", 1), ("heatFlux", 1),
)
_WIDTH = dict(_ORDER)

#: How the columns of each keyword are named: (name, number of columns, kind) per keyword,
#: kind "f" float, "i" int64, "b" bool; width 3 is stored as an (n, 3) array.
_NAMES: dict[str, dict[str, tuple[tuple[str, int, str], ...]]] = {
    "pair": {
        "pos": (("pos_i", 3, "f"), ("pos_j", 3, "f")),
        "vel": (("vel_i", 3, "f"), ("vel_j", 3, "f")),
        "id": (("id_i", 1, "i"), ("id_j", 1, "i"), ("periodic", 1, "b")),
    },
    "wall": {
        "pos": (("pos_contact", 3, "f"), ("pos_particle", 3, "f")),
        "vel": (("vel_wall", 3, "f"), ("vel_particle", 3, "f")),
        "id": (("id_mesh", 1, "i"), ("id_triangle", 1, "i"), ("id_particle", 1, "i")),
    },
}
_COMMON: dict[str, tuple[tuple[str, int, str], ...]] = {
    "force": (("force", 3, "f"),),
    "force_normal": (("force_normal", 3, "f"),),
    "force_tangential": (("force_tangential", 3, "f"),),
    "torque": (("torque", 3, "f"),),
    "contactArea": (("contact_area", 1, "f"),),
    "delta": (("overlap", 1, "f"),),
    "heatFlux": (("heat_flux", 1, "f"),),
}

#: dump custom: per-atom vectors whose components are gathered into one (n, 3) array.
_VECTORS: dict[str, tuple[str, str, str]] = {
    "position": ("x", "y", "z"),
    "velocity": ("vx", "vy", "vz"),
    "force": ("fx", "fy", "fz"),
    "omega": ("omegax", "omegay", "omegaz"),
    "torque": ("tqx", "tqy", "tqz"),
}
_INTEGER_COLUMNS: dict[str, type] = {"id": np.int64, "type": np.int32, "mol": np.int64}


@dataclass
class Snapshot:
    """One snapshot of a dump file.

    Attributes
    ----------
    path
        File it came from.
    index
        0-based number of the snapshot in the file.
    timestep
        LIGGGHTS time step of the snapshot.
    box
        (3, 2) lower and upper box bounds (m in SI runs).
    columns
        Named arrays: vectors as (n, 3), ids as int64, flags as bool.
    """

    path: str
    index: int
    timestep: int
    box: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    n_rows: int = 0

    def __len__(self) -> int:
        return self.n_rows

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    def to_frame(self):
        """Return the columns as a ``pandas.DataFrame`` (vectors split into ``_x, _y, _z``)."""
        frame = columns_frame(self.columns)
        frame.attrs.update(path=self.path, index=self.index, timestep=self.timestep)
        return frame


def columns_frame(columns) -> object:
    """A ``pandas.DataFrame`` of named arrays; (n, 3) vectors become ``name_x/_y/_z``.

    ``columns`` may be a dict of arrays or an h5py group such as ``/states/000000/pairs`` of
    ``run.h5``; the ``units`` attributes of a group are kept in ``frame.attrs["units"]``.
    """
    import pandas as pd

    data: dict[str, np.ndarray] = {}
    units: dict[str, str] = {}
    for name in columns:
        node = columns[name]
        arr = np.asarray(node[()] if hasattr(node, "attrs") else node)
        unit = node.attrs.get("units") if hasattr(node, "attrs") else None
        if arr.ndim == 1:
            names = [name]
            data[name] = arr
        elif arr.shape[1] == 3:
            names = [f"{name}_{axis}" for axis in "xyz"]
        else:
            names = [f"{name}_{k}" for k in range(arr.shape[1])]
        if arr.ndim == 2:
            for k, col in enumerate(names):
                data[col] = arr[:, k]
        if unit is not None:
            units.update(dict.fromkeys(names, unit if isinstance(unit, str) else unit.decode()))
    frame = pd.DataFrame(data)
    if units:
        frame.attrs["units"] = units
    return frame


# --------------------------------------------------------------------------- layout


def local_layout(keywords: Iterable[str], kind: str = "pair", n_columns: int | None = None,
                 history_size: int | None = None) -> list[tuple[str, int, int, str]]:
    """Column layout of a ``pair/gran/local`` or ``wall/gran/local`` array.

    Parameters
    ----------
    keywords
        Keywords given to the compute, in any order.
    kind
        ``"pair"`` or ``"wall"``.
    n_columns
        Number of columns in the dump; used to infer the width of ``history``.
    history_size
        Width of ``history`` if known (3 for ``tangential history``).

    Returns
    -------
    list of (name, first column, number of columns, kind)
        kind is ``"f"`` (float), ``"i"`` (int64) or ``"b"`` (bool).
    """
    if kind not in _NAMES:
        raise InputError("kind", kind, "one of pair, wall")
    given = list(keywords)
    unknown = [k for k in given if k not in _WIDTH]
    if unknown:
        raise InputError("keywords", ",".join(unknown),
                         "keywords of compute pair/gran/local: " + ", ".join(_WIDTH))
    wanted = set(given)
    fixed = sum(w for k, w in _ORDER if k in wanted and w is not None)
    hist = 0
    if "history" in wanted:
        if history_size is not None:
            hist = int(history_size)
        elif n_columns is not None:
            hist = n_columns - fixed
        else:
            hist = 3
        if hist < 1:
            raise InputError("history_size", hist, ">= 1 columns of history")
    layout = []
    col = 0
    for key, width in _ORDER:
        if key not in wanted:
            continue
        if key == "history":
            layout.append(("history", col, hist, "f"))
            col += hist
            continue
        for name, w, k in _NAMES[kind].get(key, _COMMON.get(key, ())):
            layout.append((name, col, w, k))
            col += w
        assert width is not None
    return layout


def _layout_width(layout: Sequence[tuple[str, int, int, str]]) -> int:
    return sum(w for _, _, w, _ in layout)


# --------------------------------------------------------------------------- low level


def open_text(path: str | os.PathLike[str]) -> io.TextIOBase:
    """Open a dump for reading as text, through gzip when the name ends in ``.gz``."""
    path = os.fspath(path)
    if path.endswith(".gz"):
        return gzip.open(path, "rt", encoding="ascii", errors="replace", newline=None)
    return open(path, encoding="ascii", errors="replace")


class _Lines:
    """A dump read line by line with the 1-based number of the last line read.

    The file is read as bytes: header lines are decoded, numeric blocks go to the parser
    undecoded (decoding 2 MB of digits per snapshot costs as much as parsing them).
    """

    def __init__(self, path: str):
        self.path = path
        # gzip's own small buffer (rather than a large one in front of it) makes a truncated
        # stream fail near the line where it ends, which the error message reports
        self.fh = gzip.open(path, "rb") if path.endswith(".gz") else open(path, "rb")
        self.lineno = 0

    def close(self) -> None:
        self.fh.close()

    #: snapshot being read, for error messages (set by the readers)
    snapshot = 0

    def readline(self) -> str:
        try:
            line = self.fh.readline()
        except (EOFError, OSError, zlib.error) as exc:
            raise self._broken(exc, 1) from None
        if line:
            self.lineno += 1
        return line.decode("ascii", errors="replace")

    def readlines(self, n: int) -> list[bytes]:
        lines: list[bytes] = []
        try:
            lines.extend(itertools.islice(self.fh, n))
        except (EOFError, OSError, zlib.error) as exc:
            raise self._broken(exc, 1) from None
        self.lineno += len(lines)
        return lines

    def _broken(self, exc: BaseException, ahead: int) -> DataError:
        return _fail(self.path, self.snapshot, self.lineno + ahead,
                     f"unreadable data, the compressed file is corrupt or truncated ({exc})")


def _fail(path: str, index: int, line: int, what: str) -> DataError:
    return DataError(f"{path}: snapshot {index}, line {line}: {what}")


def _expect_item(src: _Lines, index: int, item: str) -> str:
    line = src.readline()
    if not line:
        raise _fail(src.path, index, src.lineno + 1, f"file ends before 'ITEM: {item}'")
    text = line.strip()
    if not text.startswith("ITEM: " + item):
        raise _fail(src.path, index, src.lineno, f"expected 'ITEM: {item}', found {text[:60]!r}")
    return text


def _read_int(src: _Lines, index: int, what: str) -> int:
    line = src.readline()
    if not line:
        raise _fail(src.path, index, src.lineno + 1, f"file ends before the {what}")
    try:
        return int(line.split()[0])
    except (ValueError, IndexError):
        raise _fail(src.path, index, src.lineno, f"{what} {line.strip()[:40]!r} is not an integer"
                    ) from None


def _read_box(src: _Lines, index: int) -> np.ndarray:
    _expect_item(src, index, "BOX BOUNDS")
    box = np.empty((3, 2))
    for d in range(3):
        line = src.readline()
        try:
            lo, hi = line.split()[:2]
            box[d] = float(lo), float(hi)
        except ValueError:
            raise _fail(src.path, index, src.lineno if line else src.lineno + 1,
                        f"bad box bounds {line.strip()[:60]!r}") from None
    return box


def _parse_block(src: _Lines, index: int, n_rows: int, n_cols: int) -> np.ndarray:
    """Read ``n_rows`` lines of ``n_cols`` numbers each into an (n_rows, n_cols) array."""
    first = src.lineno + 1
    lines = src.readlines(n_rows)
    if len(lines) < n_rows:
        raise _fail(src.path, index, src.lineno + 1,
                    f"file ends after {len(lines)} of {n_rows} rows (truncated)")
    if n_rows == 0:
        return np.empty((0, n_cols))
    values = _parse_numbers(b"".join(lines), n_rows, n_cols)
    if values is None:
        _locate_bad_line(src.path, index, lines, first, n_cols)
        raise _fail(src.path, index, first, "numeric block could not be parsed")
    return values


def _parse_numbers(text: bytes, n_rows: int, n_cols: int) -> np.ndarray | None:
    """Parse a block of numbers in one vectorised call; ``None`` if it is not n_rows x n_cols.

    pandas' C tokenizer is used when available: it is faster than ``np.fromstring`` on dump
    text (compare the two "per block" rows of benchmarks/bench_dumps.py) and gives the same
    correctly rounded doubles (tests/test_dumps.py round-trips repr() of random doubles).
    A NaN makes the caller check the block line by line, since the C tokenizer fills a short
    row with NaN instead of failing; a genuine "nan" in the file then passes that check.
    """
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is a dependency
        pd = None
    if pd is not None:
        try:
            arr = pd.read_csv(io.BytesIO(text), sep=" ", header=None, engine="c", low_memory=False,
                              dtype=np.float64).to_numpy()
        except (ValueError, pd.errors.ParserError):
            return None
        if arr.shape[1] == n_cols + 1 and np.isnan(arr[:, -1]).all():
            arr = arr[:, :-1]  # LIGGGHTS ends every row with a space
        if arr.shape != (n_rows, n_cols):
            return None
        if np.isnan(arr).any():
            return None if _has_short_row(text, n_cols) else np.ascontiguousarray(arr)
        return arr
    try:
        with warnings.catch_warnings():
            # numpy warns (and stops) on the first token that is not a number
            warnings.simplefilter("error")
            values = np.fromstring(text.decode("ascii", errors="replace"), dtype=float,
                                   sep=" ")
    except (ValueError, DeprecationWarning):
        return None
    if values.size != n_rows * n_cols:
        return None
    return values.reshape(n_rows, n_cols)


def _has_short_row(text: bytes, n_cols: int) -> bool:
    return any(len(line.split()) != n_cols for line in text.splitlines())


def _locate_bad_line(path: str, index: int, lines: list[bytes], first: int, n_cols: int
                     ) -> None:
    for k, raw in enumerate(lines):
        line = raw.decode("ascii", errors="replace")
        parts = line.split()
        if len(parts) != n_cols:
            raise _fail(path, index, first + k,
                        f"{len(parts)} columns, expected {n_cols}: {line.strip()[:80]!r}")
        try:
            [float(p) for p in parts]
        except ValueError:
            raise _fail(path, index, first + k,
                        f"not a number in {line.strip()[:80]!r}") from None


def _read_head(src: _Lines, path: str, index: int, item: str, what: str
               ) -> tuple[int, int, np.ndarray, str] | None:
    """Header of the next snapshot (time step, rows, box, column header); None at the end.

    ``item`` is ``"ENTRIES"`` (dump local) or ``"ATOMS"`` (dump custom).
    """
    src.snapshot = index
    line = src.readline()
    while line and not line.strip():
        line = src.readline()
    if not line:
        return None
    if not line.startswith("ITEM: TIMESTEP"):
        raise _fail(path, index, src.lineno,
                    f"expected 'ITEM: TIMESTEP', found {line.strip()[:60]!r}")
    timestep = _read_int(src, index, "time step")
    _expect_item(src, index, f"NUMBER OF {item}")
    n_rows = _read_int(src, index, f"number of {what}")
    box = _read_box(src, index)
    return timestep, n_rows, box, _expect_item(src, index, item)


def _header_names(text: str, item: str) -> list[str]:
    return text[len("ITEM: " + item):].split()


# --------------------------------------------------------------------------- readers


def iter_local(path: str | os.PathLike[str], keywords: Iterable[str] = PAIR_KEYWORDS,
               kind: str = "pair", history_size: int | None = 3) -> Iterator[Snapshot]:
    """Yield the snapshots of a ``dump local`` of a pair/gran/local or wall/gran/local compute.

    Parameters
    ----------
    path
        Dump file, plain or gzipped (``.gz``).
    keywords
        Keywords of the compute that wrote the file (any order; the layout is LIGGGHTS'
        fixed internal order, see the module docstring).
    kind
        ``"pair"`` (pair/gran/local) or ``"wall"`` (wall/gran/local).
    history_size
        Width of ``history``: 3 for ``tangential history`` (taplab's model); models with
        rolling friction or cohesion keep more. ``None`` infers it from the column count,
        which then checks nothing else.

    Yields
    ------
    Snapshot
        Columns for ``kind="pair"``: ``pos_i, pos_j`` (n, 3); ``id_i, id_j`` int64,
        ``periodic`` bool; ``force, force_normal, force_tangential`` (n, 3); ``history``
        (n, h); ``overlap`` (n,) from ``delta``. For ``kind="wall"``: ``pos_contact,
        pos_particle``; ``id_mesh, id_triangle, id_particle``; then as for pairs.

    Raises
    ------
    DataError
        Truncated or malformed snapshot, or a column count that does not match the keywords;
        the message names the file, the snapshot index and the line.
    """
    keywords = tuple(keywords)
    local_layout(keywords, kind)  # reject bad keywords before opening the file
    path = os.fspath(path)
    src = _Lines(path)
    layout = None
    n_cols_seen = None
    try:
        for index in itertools.count():
            head = _read_head(src, path, index, "ENTRIES", "entries")
            if head is None:
                return
            timestep, n_rows, box, header = head
            n_cols = len(_header_names(header, "ENTRIES"))
            if n_cols != n_cols_seen:
                try:
                    layout = local_layout(keywords, kind, n_columns=n_cols,
                                          history_size=history_size)
                except InputError as exc:
                    raise _fail(path, index, src.lineno, str(exc)) from None
                width = _layout_width(layout)
                if width != n_cols:
                    raise _fail(path, index, src.lineno,
                                f"{n_cols} columns in the header but keywords "
                                f"{','.join(keywords)} of compute {kind}/gran/local give {width}")
                n_cols_seen = n_cols
            block = _parse_block(src, index, n_rows, n_cols)
            yield Snapshot(path, index, timestep, box, _split(block, layout), n_rows)
    finally:
        src.close()


def _split(block: np.ndarray, layout) -> dict[str, np.ndarray]:
    cols: dict[str, np.ndarray] = {}
    for name, start, width, kind in layout:
        part = block[:, start:start + width]
        if width == 1:
            part = part[:, 0]
        if kind == "i":
            part = np.rint(part).astype(np.int64)
        elif kind == "b":
            part = part != 0
        else:
            part = np.ascontiguousarray(part)
        cols[name] = part
    return cols


def iter_custom(path: str | os.PathLike[str]) -> Iterator[Snapshot]:
    """Yield the snapshots of a ``dump custom`` (or ``dump atom``) file.

    Columns are named from the ``ITEM: ATOMS`` header: ``x y z`` become ``position`` (n, 3),
    ``vx vy vz`` ``velocity``, ``fx fy fz`` ``force``, ``omegax..z`` ``omega``, ``tqx..z``
    ``torque``; ``id`` is int64, ``type`` int32; every other column keeps its name.

    Raises
    ------
    DataError
        Truncated or malformed snapshot; names the file, the snapshot index and the line.
    """
    path = os.fspath(path)
    src = _Lines(path)
    try:
        for index in itertools.count():
            head = _read_head(src, path, index, "ATOMS", "atoms")
            if head is None:
                return
            timestep, n_rows, box, header = head
            names = _header_names(header, "ATOMS")
            if not names:
                raise _fail(path, index, src.lineno, "no column names after 'ITEM: ATOMS'")
            block = _parse_block(src, index, n_rows, len(names))
            yield Snapshot(path, index, timestep, box, _custom_columns(block, names), n_rows)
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
    return cols


def read_local(path: str | os.PathLike[str], keywords: Iterable[str] = PAIR_KEYWORDS,
               kind: str = "pair", index: int = -1, history_size: int | None = 3) -> Snapshot:
    """Return one snapshot of a local dump (the last by default), streaming through the rest."""
    return _pick(iter_local(path, keywords, kind, history_size), path, index)


def read_custom(path: str | os.PathLike[str], index: int = -1) -> Snapshot:
    """Return one snapshot of a custom dump (the last by default)."""
    return _pick(iter_custom(path), path, index)


def _pick(snaps: Iterator[Snapshot], path, index: int) -> Snapshot:
    last = None
    for snap in snaps:
        if snap.index == index:
            return snap
        last = snap
    if last is None or index >= 0:
        raise DataError(f"{os.fspath(path)}: no snapshot {index} (file holds "
                        f"{0 if last is None else last.index + 1})")
    return last
