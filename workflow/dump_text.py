"""The text layer of LIGGGHTS dumps: snapshot headers, numeric blocks, and their errors.

A LIGGGHTS text dump is a sequence of snapshots, each::

    ITEM: TIMESTEP
    <step>
    ITEM: NUMBER OF <LABEL>
    <rows>
    ITEM: BOX BOUNDS [xy xz yz] <boundary flags, e.g. pp pp ff>
    <lo> <hi> [tilt]            (three lines)
    ITEM: <LABEL> <column names>
    <rows lines of numbers>

``LABEL`` is ``ATOMS`` for ``dump custom``, ``ENTRIES`` for ``dump local`` unless changed by
``dump_modify label`` (LIGGGHTS 3.8 ``dump_local.cpp``). Files are read as bytes: header lines
are decoded, numeric blocks go to the parser undecoded, and a block is parsed by one vectorised
call (pandas' C tokenizer); only when that fails is it re-read line by line to name the
offending line. Files ending in ``.gz`` are read through gzip.

Every problem is a :class:`~taplab.workflow.errors.DataError` whose message names the file,
the snapshot (0-based) and the line (1-based); a file that ends inside a snapshot raises
:class:`TruncatedDumpError`, so that a reader of a running or killed job can keep the
complete snapshots before it.
"""

from __future__ import annotations

import gzip
import io
import itertools
import os
import warnings
import zlib
from dataclasses import dataclass, field

import numpy as np
from taplab.workflow.errors import DataError


class TruncatedDumpError(DataError):
    """The file ends inside a snapshot (a running or killed job, a partial copy).

    Attributes
    ----------
    path
        The file.
    index
        0-based number of the incomplete snapshot; the snapshots before it are complete.
    line
        1-based line where the file ends (or the incomplete last line).
    """

    def __init__(self, path: str, index: int, line: int, what: str):
        self.path, self.index, self.line = path, index, line
        super().__init__(f"{path}: snapshot {index}, line {line}: {what}")


def fail(path: str, index: int, line: int, what: str) -> DataError:
    """A :class:`DataError` naming the file, the snapshot and the line."""
    return DataError(f"{path}: snapshot {index}, line {line}: {what}")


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
        (3, 2) lower and upper box bounds (m in SI runs); for a triclinic box, its bounding box.
    columns
        Named arrays: vectors as (n, 3), ids as int64, flags as bool.
    n_rows
        Number of rows (contacts or atoms).
    periodic
        (3,) True for the periodic axes of the box (from the ``BOX BOUNDS`` flags; all True
        when the header has none, so that a minimum image is always tried).
    triclinic
        True for a triclinic box (``BOX BOUNDS xy xz yz``).
    first_line
        1-based line of the first row in the file.
    kind
        ``"pair"``, ``"wall"`` (dump local) or ``"atoms"`` (dump custom).
    sources
        Column name -> the header names of the dumped columns it was taken from (for messages).
    missing
        Keywords of the compute whose columns are not in this dump (dump local only).
    """

    path: str
    index: int
    timestep: int
    box: np.ndarray
    columns: dict[str, np.ndarray] = field(default_factory=dict)
    n_rows: int = 0
    periodic: np.ndarray = field(default_factory=lambda: np.ones(3, bool))
    triclinic: bool = False
    first_line: int = 0
    kind: str = ""
    sources: dict[str, str] = field(default_factory=dict)
    missing: tuple[str, ...] = ()

    def __len__(self) -> int:
        return self.n_rows

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def __contains__(self, name: object) -> bool:
        return name in self.columns

    def line_of(self, row: int) -> int:
        """1-based file line of row ``row`` (0-based) of this snapshot."""
        return self.first_line + int(row)

    def where(self, row: int, name: str | None = None) -> str:
        """``"FILE: snapshot k, line L"`` (and the field and its header columns), for messages."""
        text = f"{self.path}: snapshot {self.index}, line {self.line_of(row)}"
        if name is not None:
            text += f", field {name}"
            if name in self.sources:
                text += f" ({self.sources[name]})"
        return text

    def to_frame(self):
        """Return the columns as a ``pandas.DataFrame`` (vectors split into ``_x, _y, _z``)."""
        from taplab.workflow.dumps import columns_frame  # import cycle: dumps imports this

        frame = columns_frame(self.columns)
        frame.attrs.update(path=self.path, index=self.index, timestep=self.timestep)
        return frame


# --------------------------------------------------------------------------- lines


def open_text(path: str | os.PathLike[str]) -> io.TextIOBase:
    """Open a dump for reading as text, through gzip when the name ends in ``.gz``."""
    path = os.fspath(path)
    if path.endswith(".gz"):
        return gzip.open(path, "rt", encoding="ascii", errors="replace", newline=None)
    return open(path, encoding="ascii", errors="replace")


class _Gzip(io.RawIOBase):
    """A gzip stream as raw reads of what is decompressed so far (``read1``), so that a
    buffer in front of it hands out every complete line before a truncated stream raises."""

    def __init__(self, fh: gzip.GzipFile):
        self.fh = fh

    def readable(self) -> bool:
        return True

    def readinto(self, buf) -> int:
        data = self.fh.read1(len(buf))
        buf[:len(data)] = data
        return len(data)

    def close(self) -> None:
        self.fh.close()
        super().close()


class Lines:
    """A dump read line by line with the 1-based number of the last line read."""

    def __init__(self, path: str):
        self.path = path
        # a large buffer in front of gzip reads ~1.4 times faster (benchmarks/bench_dumps.py)
        try:
            self.fh = (io.BufferedReader(_Gzip(gzip.open(path, "rb")), 1 << 18)
                       if path.endswith(".gz") else open(path, "rb"))
        except OSError as exc:
            raise DataError(f"{path}: cannot be read ({exc.strerror or exc})") from None
        self.lineno = 0
        #: snapshot being read, for error messages (set by the readers)
        self.snapshot = 0

    def close(self) -> None:
        self.fh.close()

    def readline(self) -> str:
        try:
            line = self.fh.readline()
        except EOFError as exc:
            raise self._cut(exc) from None
        except (OSError, zlib.error) as exc:
            raise self._broken(exc) from None
        if line and not line.endswith(b"\n") and not line.strip():
            return ""  # blank tail without a newline
        if line:
            self.lineno += 1
            if not line.endswith(b"\n"):
                raise TruncatedDumpError(self.path, self.snapshot, self.lineno,
                                         "the file ends inside this line (truncated)")
        return line.decode("ascii", errors="replace")

    def readlines(self, n: int) -> list[bytes]:
        lines: list[bytes] = []
        try:
            lines.extend(itertools.islice(self.fh, n))
        except EOFError as exc:
            self.lineno += len(lines)
            raise self._cut(exc) from None
        except (OSError, zlib.error) as exc:
            self.lineno += len(lines)
            raise self._broken(exc) from None
        self.lineno += len(lines)
        return lines

    def _cut(self, exc: BaseException) -> TruncatedDumpError:
        return TruncatedDumpError(self.path, self.snapshot, _gzip_end(self.path),
                                  f"the compressed file ends early (truncated: {exc})")

    def _broken(self, exc: BaseException) -> DataError:
        return fail(self.path, self.snapshot, _gzip_end(self.path),
                    f"unreadable data, the compressed file is corrupt ({exc})")


def _gzip_end(path: str) -> int:
    """1-based line at which a damaged gzip stream stops (read again without a buffer)."""
    n = 0
    try:
        with gzip.open(path, "rb") as fh:
            for _ in fh:
                n += 1
    except (EOFError, OSError, zlib.error):
        pass
    return n + 1


def _ends(src: Lines, what: str) -> TruncatedDumpError:
    return TruncatedDumpError(src.path, src.snapshot, src.lineno + 1,
                              f"file ends before {what} (truncated)")


def _expect_item(src: Lines, item: str) -> str:
    line = src.readline()
    if not line:
        raise _ends(src, f"'ITEM: {item}'")
    text = line.strip()
    if not text.startswith("ITEM: " + item):
        raise fail(src.path, src.snapshot, src.lineno,
                   f"expected 'ITEM: {item}', found {text[:60]!r}")
    return text


def _read_int(src: Lines, what: str) -> int:
    line = src.readline()
    if not line:
        raise _ends(src, f"the {what}")
    try:
        return int(line.split()[0])
    except (ValueError, IndexError):
        raise fail(src.path, src.snapshot, src.lineno,
                   f"{what} {line.strip()[:40]!r} is not an integer") from None


@dataclass
class Head:
    """Header of one snapshot."""

    timestep: int
    n_rows: int
    box: np.ndarray
    periodic: np.ndarray
    triclinic: bool
    label: str
    names: list[str]
    header_line: int


def _read_box(src: Lines) -> tuple[np.ndarray, np.ndarray, bool]:
    text = _expect_item(src, "BOX BOUNDS")
    flags = text[len("ITEM: BOX BOUNDS"):].split()
    triclinic = flags[:3] == ["xy", "xz", "yz"]
    if triclinic:
        flags = flags[3:]
    periodic = np.ones(3, bool)
    if len(flags) == 3:
        periodic = np.array([f.startswith("p") for f in flags])
    box = np.empty((3, 2))
    for d in range(3):
        line = src.readline()
        if not line:
            raise _ends(src, "the box bounds")
        try:
            lo, hi = line.split()[:2]
            box[d] = float(lo), float(hi)
        except ValueError:
            raise fail(src.path, src.snapshot, src.lineno,
                       f"bad box bounds {line.strip()[:60]!r}") from None
    return box, periodic, triclinic


def read_head(src: Lines, index: int, label: str | None = None) -> Head | None:
    """Header of the next snapshot; ``None`` at the end of the file.

    ``label`` is the expected item (``"ATOMS"``); ``None`` accepts any (``dump_modify label``).
    """
    src.snapshot = index
    line = src.readline()
    while line and not line.strip():
        line = src.readline()
    if not line:
        return None
    if not line.startswith("ITEM: TIMESTEP"):
        raise fail(src.path, index, src.lineno,
                   f"expected 'ITEM: TIMESTEP', found {line.strip()[:60]!r}")
    timestep = _read_int(src, "time step")
    count = _expect_item(src, "NUMBER OF ")
    found = count[len("ITEM: NUMBER OF "):].strip()
    if label is not None and found != label:
        raise fail(src.path, index, src.lineno,
                   f"expected 'ITEM: NUMBER OF {label}', found {count[:60]!r}")
    n_rows = _read_int(src, f"number of {found.lower()}")
    if n_rows < 0:
        raise fail(src.path, index, src.lineno, f"negative number of rows {n_rows}")
    box, periodic, triclinic = _read_box(src)
    header = _expect_item(src, found)
    names = header[len("ITEM: " + found):].split()
    return Head(timestep, n_rows, box, periodic, triclinic, found, names, src.lineno)


# --------------------------------------------------------------------------- numbers


def parse_block(src: Lines, n_rows: int, n_cols: int) -> np.ndarray:
    """Read ``n_rows`` lines of ``n_cols`` numbers each into an (n_rows, n_cols) array."""
    first = src.lineno + 1
    lines = src.readlines(n_rows)
    partial = bool(lines) and not lines[-1].endswith(b"\n")
    if len(lines) < n_rows or partial:
        complete = len(lines) - partial
        raise TruncatedDumpError(src.path, src.snapshot, first + complete,
                                 f"file ends after {complete} of {n_rows} rows (truncated)")
    if n_rows == 0:
        return np.empty((0, n_cols))
    values = parse_numbers(b"".join(lines), n_rows, n_cols)
    if values is None:
        _locate_bad_line(src.path, src.snapshot, lines, first, n_cols)
        raise fail(src.path, src.snapshot, first, "numeric block could not be parsed")
    return values


def parse_numbers(text: bytes, n_rows: int, n_cols: int) -> np.ndarray | None:
    """Parse a block of numbers in one vectorised call; ``None`` if it is not n_rows x n_cols.

    pandas' C tokenizer is faster than ``np.fromstring`` on dump text (compare the two "per
    block" rows of benchmarks/bench_dumps.py) and gives the same correctly rounded doubles
    (tests/test_dumps.py round-trips repr() of random doubles). A NaN makes the caller check
    the block line by line, since the C tokenizer fills a short row with NaN instead of
    failing; a genuine "nan" in the file then passes that check.
    """
    try:
        import pandas as pd
    except ImportError:  # pragma: no cover - pandas is a dependency
        pd = None
    if pd is not None:
        try:
            # low_memory=False would cost 40 % more here (measured), and the dtype is fixed
            arr = pd.read_csv(io.BytesIO(text), sep=" ", header=None, engine="c",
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
    try:  # pragma: no cover - pandas is a dependency
        with warnings.catch_warnings():
            # numpy warns (and stops) on the first token that is not a number
            warnings.simplefilter("error")
            values = np.fromstring(text.decode("ascii", errors="replace"), dtype=float,
                                   sep=" ")
    except (ValueError, DeprecationWarning):  # pragma: no cover
        return None
    if values.size != n_rows * n_cols:  # pragma: no cover
        return None
    return values.reshape(n_rows, n_cols)  # pragma: no cover


def _has_short_row(text: bytes, n_cols: int) -> bool:
    return any(len(line.split()) != n_cols for line in text.splitlines())


def _locate_bad_line(path: str, index: int, lines: list[bytes], first: int, n_cols: int
                     ) -> None:
    for k, raw in enumerate(lines):
        line = raw.decode("ascii", errors="replace")
        parts = line.split()
        if len(parts) != n_cols:
            raise fail(path, index, first + k,
                       f"{len(parts)} columns, expected {n_cols}: {line.strip()[:80]!r}")
        try:
            [float(p) for p in parts]
        except ValueError:
            raise fail(path, index, first + k, f"not a number in {line.strip()[:80]!r}"
                       ) from None
