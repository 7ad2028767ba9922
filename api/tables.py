"""Tables as pandas DataFrames: a run's per-tap rows, a set's members, and their units.

The per-tap rows are ``summary.json``'s ``taps`` (written by ``taplab run``, completed by
``taplab analyze``); :data:`TAP_UNITS` gives the unit and meaning of each column, and
``docs/python.md`` lists them. pandas is imported by the functions that build a frame only.
"""

from __future__ import annotations

import dataclasses
import re
from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING, Any

from taplab.workflow.errors import InputError
from taplab.workflow.results import TAP_COLUMNS

if TYPE_CHECKING:
    import pandas as pd

#: The nested column of per-tap yield fractions by absolute slip, ``{"1e-09": F, ...}``.
BY_SLIP = "sliding_fraction_by_slip_m"

#: column of the per-tap table -> (unit, meaning); ``1`` is dimensionless, ``""`` is text or a
#: flag.
TAP_UNITS: dict[str, tuple[str, str]] = {
    **TAP_COLUMNS,
    "stage": ("", "the stage's kind: prepare, compact, null, gentle or reset"),
    "quiet": ("", "true if the pile came to rest after the tap, false if the relaxation cap "
                  "ended it"),
    "kept_particles": ("", "true if the rest state after the tap kept its particles"),
    "kept_contacts": ("", "true if the rest state after the tap kept its contacts"),
    "sliding_fraction": ("1", "F, the yield fraction: (contacts lost + contacts slid) / "
                              "contacts before the tap (analyze; NaN where the state before "
                              "the tap was not kept)"),
    "n_contacts_before": ("1", "contacts before the tap (analyze)"),
    "yield_uncertain": ("1", "contacts whose slide verdict the bead rotations make uncertain "
                             "(analyze)"),
    "created_fraction": ("1", "contacts the tap created / contacts after it (analyze)"),
    f"{BY_SLIP}[s]": ("1", "F(> s): F with 'slid' = slipped by more than s metres, one column "
                           "per threshold s = 1e-10, 1e-09, 1e-08 (analyze)"),
}


def by_slip_column(key: str) -> str:
    """The column of ``sliding_fraction_by_slip_m[key]``, e.g. ``...[1e-09]`` (s in m)."""
    return f"{BY_SLIP}[{key}]"


def unit_of(column: str) -> str | None:
    """The unit of a per-tap column (``None`` for a column taplab does not know)."""
    if column.startswith(f"{BY_SLIP}["):
        return TAP_UNITS[f"{BY_SLIP}[s]"][0]
    spec = TAP_UNITS.get(column)
    return spec[0] if spec else None


def _slip_order(key: str) -> tuple[int, float, str]:
    try:
        return (0, float(key), key)
    except ValueError:
        return (1, 0.0, key)


def tap_rows(rows: Iterable[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """summary.json's tap rows with the nested slip fractions as columns of their own."""
    out = []
    for row in rows:
        flat: dict[str, Any] = {}
        for key, value in row.items():
            if key == BY_SLIP and isinstance(value, Mapping):
                for s in sorted(value, key=_slip_order):
                    flat[by_slip_column(str(s))] = value[s]
            else:
                flat[key] = value
        out.append(flat)
    return out


def taps_frame(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """The per-tap table as a DataFrame indexed by tap number (``tap``, the ``index`` column).

    Columns are those of the rows, in the order they first appear; the slip fractions are
    :func:`by_slip_column` columns. ``frame.attrs["units"]`` maps each column to its unit.
    A row without a value for a column holds NaN (``None`` in a column of flags).
    """
    import pandas as pd

    flat = tap_rows(rows)
    columns: dict[str, None] = {}
    for row in flat:
        columns.update(dict.fromkeys(row))
    frame = typed(pd.DataFrame.from_records(flat, columns=list(columns)))
    if "index" in frame and frame["index"].notna().all() and frame["index"].is_unique:
        frame.index = pd.Index(frame["index"].astype("int64"), name="tap")
    frame.attrs["units"] = {c: unit_of(c) for c in frame.columns}
    return frame


def typed(frame: pd.DataFrame) -> pd.DataFrame:
    """JSON's ``null`` as pandas' missing values: NaN in a column of numbers (and in one of
    nothing but nulls, a number not measured), ``<NA>`` in a column of flags."""
    for name in frame.columns:
        col = frame[name]
        if col.dtype != object:
            continue
        values = [v for v in col if v is not None and v == v]
        if all(isinstance(v, bool) for v in values) and values:
            frame[name] = col.astype("boolean")
        elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
            frame[name] = col.astype(float)
    return frame


_CI = re.compile(r"ci95$")


def flat_row(row: Mapping[str, Any]) -> dict[str, Any]:
    """One table row: a dict of scalars becomes ``key[sub]`` columns, a ``*ci95`` pair
    ``key[lo]`` and ``key[hi]``; any other nested value stays as it is."""
    out: dict[str, Any] = {}
    for key, value in row.items():
        if isinstance(value, Mapping) and value and all(_scalar(v) for v in value.values()):
            out.update({f"{key}[{k}]": v for k, v in value.items()})
        elif (_CI.search(key) and isinstance(value, list | tuple) and len(value) == 2
              and all(_scalar(v) for v in value)):
            out[f"{key}[lo]"], out[f"{key}[hi]"] = value
        else:
            out[key] = value
    return out


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, bool | int | float | str)


def rows_frame(rows: Iterable[Mapping[str, Any]]) -> pd.DataFrame:
    """A DataFrame of JSON rows (a set's ``members``, a campaign's records), :func:`flat_row`."""
    import pandas as pd

    flat = [flat_row(r) for r in rows]
    columns: dict[str, None] = {}
    for row in flat:
        columns.update(dict.fromkeys(row))
    return typed(pd.DataFrame.from_records(flat, columns=list(columns)))


def options(kind: type, given: Mapping[str, Any], what: str) -> Any:
    """``kind(**given)`` for an options dataclass, refusing a keyword it does not have."""
    names = [f.name for f in dataclasses.fields(kind)]
    for key in given:
        if key not in names:
            raise InputError(key, given[key], f"a keyword of {what}: {', '.join(names)}")
    return kind(**given)
