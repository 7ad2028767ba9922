"""Pack-to-pack statistics: means and standard errors of a quantity over independent packs.

A replica set (:mod:`taplab.workflow.replicas`) measures every observable once per pack. The
error of their mean is the pack-to-pack one: ``sem = std(ddof=1) / sqrt(n)`` over the ``n``
packs that have a value. A pack without a value (a fit that failed, a tap it did not keep) is
left out and counted, never replaced by a guess. These functions take numbers and arrays only.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from taplab.workflow.errors import InputError


@dataclass(frozen=True)
class Spread:
    """Mean and standard error of one quantity over packs.

    Attributes
    ----------
    mean
        Mean over the packs with a finite value (``None`` if none has one).
    sem
        Pack-to-pack standard error of that mean, ``std(ddof=1) / sqrt(n)`` (``None`` with
        fewer than two values).
    std
        Sample standard deviation over the packs (``None`` with fewer than two values).
    n
        Packs with a finite value.
    missing
        Packs without one.
    """

    mean: float | None
    sem: float | None
    std: float | None
    n: int
    missing: int

    def keys(self, name: str) -> dict[str, float | int | None]:
        """``{name_mean, name_sem, name_n}``: the flat keys of a replica set's ``fit.json``."""
        return {f"{name}_mean": self.mean, f"{name}_sem": self.sem, f"{name}_n": self.n}


def _finite(v: object) -> float | None:
    if v is None or isinstance(v, bool):
        return None
    try:
        x = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def spread(values: Sequence[float | None]) -> Spread:
    """Mean and pack-to-pack standard error of one value per pack.

    Parameters
    ----------
    values
        One entry per pack; ``None``, NaN and infinities mark a pack without a value.

    Returns
    -------
    Spread
    """
    ok = [x for v in values if (x := _finite(v)) is not None]
    n = len(ok)
    if n == 0:
        return Spread(None, None, None, 0, len(values))
    a = np.asarray(ok, float)
    mean = float(a.mean())
    if n < 2:
        return Spread(mean, None, None, 1, len(values) - 1)
    std = float(a.std(ddof=1))
    return Spread(mean, std / math.sqrt(n), std, n, len(values) - n)


@dataclass(frozen=True)
class CurveSpread:
    """Mean and standard error over packs of a curve sampled at shared abscissae.

    Attributes
    ----------
    x
        The abscissae where at least one pack has a value, ascending.
    mean, sem
        Per abscissa, over the packs with a value there (NaN where undefined: no value, or
        one value for ``sem``).
    n
        Packs with a value at each abscissa.
    """

    x: NDArray[np.float64]
    mean: NDArray[np.float64]
    sem: NDArray[np.float64]
    n: NDArray[np.int64]
    per_x: list[Spread] = field(default_factory=list, repr=False)


def curve_spread(xs: Sequence[ArrayLike], ys: Sequence[ArrayLike]) -> CurveSpread:
    """Mean and sem over packs, abscissa by abscissa, of curves sampled at the same points.

    The packs of one protocol share their schedule (taps, waiting times), so their curves
    are matched by equal abscissae; a pack missing a point (or holding NaN there) is left
    out of that point only.

    Parameters
    ----------
    xs, ys
        One abscissa array and one value array per pack (each pair of equal length).

    Raises
    ------
    InputError
        When a pack's ``x`` and ``y`` differ in length, or a pack repeats an abscissa.
    """
    if len(xs) != len(ys):
        raise InputError("curves", (len(xs), len(ys)), "as many abscissa arrays as value arrays")
    tables: list[dict[float, float]] = []
    for k, (x, y) in enumerate(zip(xs, ys, strict=True)):
        x = np.asarray(x, float).ravel()
        y = np.asarray(y, float).ravel()
        if x.shape != y.shape:
            raise InputError(f"curves[{k}]", (x.size, y.size), "x and y of equal length")
        if np.unique(x).size != x.size:
            raise InputError(f"curves[{k}].x", x.tolist(), "distinct abscissae")
        tables.append(dict(zip(x.tolist(), y.tolist(), strict=True)))
    grid = sorted({x for t in tables for x, y in t.items() if math.isfinite(y)})
    per_x = [spread([t.get(x) for t in tables]) for x in grid]
    nan = float("nan")
    return CurveSpread(
        x=np.asarray(grid, float),
        mean=np.asarray([nan if s.mean is None else s.mean for s in per_x], float),
        sem=np.asarray([nan if s.sem is None else s.sem for s in per_x], float),
        n=np.asarray([s.n for s in per_x], np.int64), per_x=per_x)


def paired_difference(on: Sequence[float | None], off: Sequence[float | None]) -> Spread:
    """Mean and sem of ``on[k] - off[k]`` over the packs that have both values.

    The effect of a knob measured on the same packs with the knob on and off: the pack's own
    scatter cancels in each difference, so the sem is that of the knob alone. A pack missing
    either value is left out (counted in ``missing``).

    Raises
    ------
    InputError
        When ``on`` and ``off`` do not hold one value per pack each.
    """
    if len(on) != len(off):
        raise InputError("paired values", (len(on), len(off)),
                         "one value per pack with the knob on and one with it off")
    diffs = [None if (a := _finite(x)) is None or (b := _finite(y)) is None else a - b
             for x, y in zip(on, off, strict=True)]
    return spread(diffs)


def summarise(values: Mapping[str, Sequence[float | None]]) -> dict[str, float | int | None]:
    """Flat ``{name_mean, name_sem, name_n}`` for every quantity of ``values``.

    Parameters
    ----------
    values
        Quantity name to one value per pack (``None`` where a pack has none).
    """
    out: dict[str, float | int | None] = {}
    for name, vals in values.items():
        out.update(spread(vals).keys(name))
    return out


def missing(values: Mapping[str, Sequence[float | None]]) -> dict[str, int]:
    """How many packs lack each quantity (only the quantities some pack lacks)."""
    return {name: m for name, vals in values.items() if (m := spread(vals).missing)}
