"""Column layout of ``compute pair/gran/local`` and ``wall/gran/local``, and of the dumps of them.

The compute's array
-------------------
The compute writes its values in a fixed internal order, whatever the order of the keywords
in the command (LIGGGHTS 3.8 ``src/compute_pair_gran_local.cpp``, ``add_pair``, ``add_wall_1``,
``add_wall_2``, ``add_heat``; checked on dumps of the Debian build, see
``tests/data/contacts/README.md``)::

    pos (6), vel (6), id (3), force (3), force_normal (3), force_tangential (3),
    torque (3), torque_normal (3), torque_tangential (3), history (model dependent; 3 for
    tangential history), contactArea (1), delta (1), contactPoint (3), ms_id (2),
    heatFlux (1, always the last column)

Without any keyword the compute stores ``pos vel id force torque history contactArea``
(:data:`DEFAULT_KEYWORDS`). Asking a dump for a column beyond the array is an error in
LIGGGHTS, so a dump never holds more columns than this layout.

Wall contacts (``wall/gran/local``) have the same columns with other meanings: ``pos`` is the
contact point then the particle centre, ``vel`` the wall's then the particle's velocity, ``id``
the mesh (0-based index in the ``fix wall/gran``), the triangle id and the particle id. Two
columns are not written by LIGGGHTS 3.8 for walls and are not returned: the ``contactPoint``
triplet (``add_wall_2`` skips it; the contact point is ``pos``) and the first ``ms_id`` value;
the multisphere body of the particle is the second ``ms_id`` value, or, when ``contactPoint``
is also requested, the second ``contactPoint`` column (``add_wall_2`` does not step over the
triplet before writing it). The LIGGGHTS sources say so line by line; the test data show it.

The dump's columns
------------------
``dump local`` writes the columns it is given, in the order given, and names them in its
``ITEM: ENTRIES`` header exactly as given (``c_ID[k]``, 1-based). :func:`header_columns` reads
those names back into compute columns, so a dump of some of the columns, in any order, is read
right; only when the names are not ``c_ID[k]`` (a file written by another tool) are the columns
taken to be the whole array in LIGGGHTS' order.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from taplab.workflow.errors import InputError

#: LIGGGHTS 3.8's output order of the contact computes and the width of each keyword
#: (``None``: ``history``, whose width depends on the contact model).
KEYWORD_ORDER: tuple[tuple[str, int | None], ...] = (
    ("pos", 6), ("vel", 6), ("id", 3), ("force", 3), ("force_normal", 3),
    ("force_tangential", 3), ("torque", 3), ("torque_normal", 3), ("torque_tangential", 3),
    ("history", None), ("contactArea", 1), ("delta", 1), ("contactPoint", 3), ("ms_id", 2),
    ("heatFlux", 1),
)
WIDTHS: dict[str, int | None] = dict(KEYWORD_ORDER)

#: What the compute stores when it is given no keyword.
DEFAULT_KEYWORDS: tuple[str, ...] = (
    "pos", "vel", "id", "force", "torque", "history", "contactArea",
)
#: Keywords of the pair compute that taplab decks request (any order gives the same layout).
PAIR_KEYWORDS: tuple[str, ...] = (
    "pos", "id", "force", "force_normal", "force_tangential", "history", "delta",
)
#: Keywords of the wall compute that taplab decks request.
WALL_KEYWORDS: tuple[str, ...] = PAIR_KEYWORDS

#: Keywords that the compute accepts but that add no column.
_SILENT = ("verbose",)

#: (name, number of columns, kind) per keyword; kind "f" float, "i" int64, "b" bool, and
#: name None for columns that LIGGGHTS does not write (see the module docstring).
_Spec = tuple[tuple[str | None, int, str], ...]
_NAMES: dict[str, dict[str, _Spec]] = {
    "pair": {
        "pos": (("pos_i", 3, "f"), ("pos_j", 3, "f")),
        "vel": (("vel_i", 3, "f"), ("vel_j", 3, "f")),
        "id": (("id_i", 1, "i"), ("id_j", 1, "i"), ("periodic", 1, "b")),
        "contactPoint": (("contact_point", 3, "f"),),
        "ms_id": (("ms_id_i", 1, "i"), ("ms_id_j", 1, "i")),
    },
    "wall": {
        "pos": (("pos_contact", 3, "f"), ("pos_particle", 3, "f")),
        "vel": (("vel_wall", 3, "f"), ("vel_particle", 3, "f")),
        "id": (("id_mesh", 1, "i"), ("id_triangle", 1, "i"), ("id_particle", 1, "i")),
        "contactPoint": ((None, 3, "f"),),
        "ms_id": ((None, 1, "i"), ("ms_id_particle", 1, "i")),
    },
}
_COMMON: dict[str, _Spec] = {
    "force": (("force", 3, "f"),),
    "force_normal": (("force_normal", 3, "f"),),
    "force_tangential": (("force_tangential", 3, "f"),),
    "torque": (("torque", 3, "f"),),
    "torque_normal": (("torque_normal", 3, "f"),),
    "torque_tangential": (("torque_tangential", 3, "f"),),
    "contactArea": (("contact_area", 1, "f"),),
    "delta": (("overlap", 1, "f"),),
    "heatFlux": (("heat_flux", 1, "f"),),
}

KINDS = ("pair", "wall")


@dataclass(frozen=True)
class Field:
    """One named column (or vector of columns) of the compute's array.

    Attributes
    ----------
    name
        Name in a :class:`~taplab.workflow.dump_text.Snapshot` (``force_normal``, ``id_i``).
    keyword
        Compute keyword it belongs to.
    columns
        0-based columns of the compute's array, in component order.
    dtype
        ``"f"`` float, ``"i"`` int64 or ``"b"`` bool.
    """

    name: str
    keyword: str
    columns: tuple[int, ...]
    dtype: str


@dataclass(frozen=True)
class ComputeLayout:
    """The array of one contact compute: its keywords, width and named fields."""

    keywords: tuple[str, ...]
    kind: str
    width: int
    history_size: int
    fields: tuple[Field, ...]

    def columns_of(self, keyword: str) -> range:
        """0-based compute columns of ``keyword`` (empty if the compute lacks it)."""
        if keyword not in self.keywords:
            return range(0)
        start = _first_column(self.keywords, keyword, self.history_size)
        width = WIDTHS[keyword]
        return range(start, start + (self.history_size if width is None else width))


def parse_keywords(keywords: str | Iterable[str], option: str = "keywords") -> tuple[str, ...]:
    """Validate compute keywords (a comma separated string or an iterable), in LIGGGHTS order.

    Raises
    ------
    InputError
        An unknown keyword or a repeated one; the message lists the valid keywords.
    """
    given = ([k.strip() for k in keywords.split(",") if k.strip()]
             if isinstance(keywords, str) else [str(k) for k in keywords])
    unknown = [k for k in given if k not in WIDTHS and k not in _SILENT]
    if unknown:
        raise InputError(option, ",".join(unknown),
                         "keywords of compute pair/gran/local: " + ", ".join(WIDTHS))
    repeated = sorted({k for k in given if given.count(k) > 1})
    if repeated:
        raise InputError(option, ",".join(repeated), "each keyword once")
    if not any(k in WIDTHS for k in given):
        raise InputError(option, ",".join(given), "at least one keyword with columns")
    return tuple(k for k, _ in KEYWORD_ORDER if k in given)


def fixed_width(keywords: Iterable[str]) -> int:
    """Number of columns of ``keywords`` other than ``history``."""
    wanted = set(keywords)
    return sum(w for k, w in KEYWORD_ORDER if k in wanted and w is not None)


def compute_layout(keywords: Iterable[str], kind: str = "pair", history_size: int = 3
                   ) -> ComputeLayout:
    """Layout of the array of a ``pair/gran/local`` or ``wall/gran/local`` compute.

    Parameters
    ----------
    keywords
        Keywords given to the compute, in any order.
    kind
        ``"pair"`` or ``"wall"``.
    history_size
        Width of ``history`` (3 for ``tangential history``); ignored without ``history``.

    Returns
    -------
    ComputeLayout
    """
    if kind not in _NAMES:
        raise InputError("kind", kind, "one of pair, wall")
    keys = parse_keywords(keywords)
    hist = int(history_size) if "history" in keys else 0
    if "history" in keys and hist < 1:
        raise InputError("history_size", history_size, ">= 1 columns of history")
    fields: list[Field] = []
    col = 0
    for key in keys:
        if key == "history":
            fields.append(Field("history", key, tuple(range(col, col + hist)), "f"))
            col += hist
            continue
        for name, w, dtype in _NAMES[kind].get(key, _COMMON.get(key, ())):
            if name is not None:
                fields.append(Field(name, key, tuple(range(col, col + w)), dtype))
            col += w
    if kind == "wall" and "ms_id" in keys and "contactPoint" in keys:
        # add_wall_2 writes the particle's body into the second contactPoint column
        cp = _first_column(keys, "contactPoint", hist)
        fields = [f for f in fields if f.name != "ms_id_particle"]
        fields.append(Field("ms_id_particle", "ms_id", (cp + 1,), "i"))
    return ComputeLayout(keys, kind, col, hist, tuple(fields))


def _first_column(keys: Sequence[str], keyword: str, hist: int) -> int:
    col = 0
    for key, width in KEYWORD_ORDER:
        if key == keyword:
            return col
        if key in keys:
            col += hist if width is None else width
    raise KeyError(keyword)


def local_layout(keywords: Iterable[str], kind: str = "pair", n_columns: int | None = None,
                 history_size: int | None = None) -> list[tuple[str, int, int, str]]:
    """Column layout as (name, first column, number of columns, kind) tuples.

    ``history_size=None`` infers the width of ``history`` from ``n_columns`` (3 when neither
    is given). Kept for callers of the fixed layout; the readers use :func:`compute_layout`.
    """
    keys = parse_keywords(keywords)
    if history_size is None:
        history_size = 3 if n_columns is None else n_columns - fixed_width(keys)
    lay = compute_layout(keys, kind, history_size)
    return [(f.name, f.columns[0], len(f.columns), f.dtype)
            for f in sorted(lay.fields, key=lambda f: f.columns[0])]


_COMPUTE_NAME = re.compile(r"c_([^\[\]\s]+)\[(\d+)\]\Z")


@dataclass(frozen=True)
class HeaderColumns:
    """What the ``ITEM: ENTRIES`` names of a dump say about its columns.

    Attributes
    ----------
    compute
        ID of the compute the columns come from (``None`` when the names are not ``c_ID[k]``).
    columns
        0-based compute column of each dumped column (``None`` for ``index`` columns);
        empty when ``compute`` is ``None``.
    """

    compute: str | None
    columns: tuple[int | None, ...]


def header_columns(names: Sequence[str]) -> HeaderColumns:
    """Read the dump's column names: ``c_ID[k]`` -> compute column k - 1, ``index`` -> None.

    Returns ``HeaderColumns(None, ())`` when any name is neither, so that the caller falls
    back to the fixed layout.

    Raises
    ------
    ValueError
        The names refer to more than one compute, or one column appears twice (the message
        says which).
    """
    ids: list[str] = []
    cols: list[int | None] = []
    for name in names:
        if name == "index":
            cols.append(None)
            continue
        m = _COMPUTE_NAME.match(name)
        if m is None or int(m.group(2)) < 1:
            return HeaderColumns(None, ())
        if m.group(1) not in ids:
            ids.append(m.group(1))
        cols.append(int(m.group(2)) - 1)
    if not ids:
        return HeaderColumns(None, ())
    if len(ids) > 1:
        raise ValueError("the columns come from computes " + ", ".join(f"c_{i}" for i in ids)
                         + "; taplab reads one contact compute per file")
    seen = [c for c in cols if c is not None]
    twice = sorted({c for c in seen if seen.count(c) > 1})
    if twice:
        raise ValueError(f"column c_{ids[0]}[{twice[0] + 1}] is dumped twice")
    return HeaderColumns(ids[0], tuple(cols))
