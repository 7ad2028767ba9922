"""Numbers as text: the one rule for a value, its 95 % interval or its pack-to-pack error."""

from __future__ import annotations

from typing import Any


def is_number(value: Any) -> bool:
    """True for a finite int or float (not a bool)."""
    return (isinstance(value, (int, float)) and not isinstance(value, bool)
            and value == value and abs(value) != float("inf"))


def num(value: Any, digits: int = 3) -> str:
    """A number with ``digits`` significant digits (``—`` for anything else)."""
    if not is_number(value):
        return "—"
    return f"{float(value):.{digits}g}"


def interval(value: Any, ci: Any, digits: int = 3) -> str:
    """``value [lo, hi]`` (95 % interval), or the value alone."""
    text = num(value, digits)
    if isinstance(ci, (list, tuple)) and len(ci) == 2 and all(is_number(c) for c in ci):
        text += f" [{num(ci[0], digits)}, {num(ci[1], digits)}]"
    return text


def mean_sem(mean: Any, sem: Any, n: Any = None, digits: int = 3, missing: str = "—",
             packs: str = " packs") -> str:
    """``mean ± sem (n packs)`` over packs; without a sem (one pack) the mean alone.

    ``packs`` is what follows the count (``""`` prints ``(3)``); ``missing`` stands for a
    mean that is not a number.
    """
    if not is_number(mean):
        return missing
    count = "" if n is None else (f" (1{packs[:-1] if packs.endswith('s') else packs})"
                                  if n == 1 else f" ({n}{packs})")
    if not is_number(sem):
        return f"{num(mean, digits)}{count}"
    return f"{num(mean, digits)} ± {num(sem, 2)}{count}"
