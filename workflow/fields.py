"""Validated, unit-explicit dataclass fields and the generic mapping -> dataclass loader.

Every field declares its SI unit, its allowed range and where its default comes from, so that
bad input is answered with the field's dotted path, the value and the allowed range.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, TypeVar

from taplab.workflow.errors import InputError

T = TypeVar("T")


def spec(default: Any, unit: str = "1", *, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False, hi_open: bool = False, choices: tuple[Any, ...] | None = None,
         doc: str = "", source: str = "", added: bool = False) -> Any:
    """A dataclass field with unit, range and provenance in its metadata.

    Parameters
    ----------
    default
        Default value (a list default is copied per instance).
    unit
        SI unit of the value, ``"1"`` for dimensionless.
    lo, hi
        Allowed bounds (inclusive unless ``lo_open``/``hi_open``); ``None`` for unbounded.
    choices
        Allowed values for a string field.
    doc
        What the value means.
    source
        Where the default comes from (paper, a handbook value, a benchmark).
    added
        A key added after runs were keyed: at its default it stays out of the hashes
        (:func:`inputs_only`), so every run and cached stage made before it keeps its key.
    """
    meta = {"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open,
            "choices": choices, "doc": doc, "source": source, "added": added}
    if isinstance(default, list):
        return dataclasses.field(default_factory=lambda: list(default), metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


def allowed_text(meta: Mapping[str, Any]) -> str:
    """Human-readable allowed range of a field from its metadata."""
    if meta.get("choices"):
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta.get("lo"), meta.get("hi")
    unit = meta.get("unit", "1")
    u = "" if unit == "1" else f" {unit}"
    lo_s = "(" if meta.get("lo_open") else "["
    hi_s = ")" if meta.get("hi_open") else "]"
    if lo is None and hi is None:
        return "any number"
    if hi is None:
        return f"{'>' if meta.get('lo_open') else '>='} {lo:g}{u}"
    if lo is None:
        return f"{'<' if meta.get('hi_open') else '<='} {hi:g}{u}"
    return f"a value in {lo_s}{lo:g}, {hi:g}{hi_s}{u}"


def _check_range(path: str, value: float, meta: Mapping[str, Any], source: str | None) -> None:
    lo, hi = meta.get("lo"), meta.get("hi")
    # TOML integers are unbounded: math.isfinite would overflow on one beyond 1e308
    bad = isinstance(value, float) and not math.isfinite(value)
    if lo is not None:
        bad |= value <= lo if meta.get("lo_open") else value < lo
    if hi is not None:
        bad |= value >= hi if meta.get("hi_open") else value > hi
    if bad:
        raise InputError(path, value, allowed_text(meta), source)


def _strip_optional(tp: Any) -> tuple[Any, bool]:
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0], True
    return tp, False


def coerce(path: str, value: Any, tp: Any, meta: Mapping[str, Any], source: str | None) -> Any:
    """Check ``value`` against the type ``tp`` and the field metadata; return the clean value."""
    tp, optional = _strip_optional(tp)
    if value is None:
        if optional:
            return None
        raise InputError(path, value, f"a value of type {getattr(tp, '__name__', tp)}", source)
    if dataclasses.is_dataclass(tp):
        return load(tp, value, path, source)
    origin = typing.get_origin(tp)
    if origin in (list, tuple):
        (item_tp, *_) = typing.get_args(tp) or (Any,)
        if not isinstance(value, (list, tuple)):
            raise InputError(path, value, "a list", source)
        out = [coerce(f"{path}[{i}]", v, item_tp, meta, source) for i, v in enumerate(value)]
        return tuple(out) if origin is tuple else out
    if tp is bool:
        if not isinstance(value, bool):
            raise InputError(path, value, "true or false", source)
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                value = int(value)
            else:
                raise InputError(path, value, "an integer " + allowed_text(meta), source)
        _check_range(path, value, meta, source)
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise InputError(path, value, "a number " + allowed_text(meta), source)
        try:
            value = float(value)
        except OverflowError:
            raise InputError(path, value, "a number " + allowed_text(meta), source) from None
        _check_range(path, value, meta, source)
        return value
    if tp is str:
        if not isinstance(value, str):
            raise InputError(path, value, "a string", source)
        if meta.get("choices") and value not in meta["choices"]:
            raise InputError(path, value, allowed_text(meta), source)
        return value
    if tp is Any:
        return value
    if tp is dict:
        if not isinstance(value, Mapping):
            raise InputError(path, value, "a table", source)
        return dict(value)
    raise TypeError(f"unsupported field type {tp!r} at {path}")  # pragma: no cover


def load(cls: type[T], data: Any, path: str = "", source: str | None = None) -> T:
    """Build dataclass ``cls`` from a mapping, refusing unknown keys and checking every field.

    Parameters
    ----------
    cls
        A dataclass whose fields were declared with :func:`spec` (or nested dataclasses).
    data
        The mapping (e.g. a TOML table).
    path
        Dotted path of ``data`` in the whole document, for error messages.
    source
        File name, for error messages.
    """
    if not isinstance(data, Mapping):
        raise InputError(path or "<top>", data, "a table of keys", source)
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        where = f"{path}.{unknown[0]}" if path else (unknown[0] or '""')
        raise InputError(where, data[unknown[0]],
                         "no such key; known keys: " + ", ".join(sorted(fields)), source)
    kwargs = {}
    for name, f in fields.items():
        sub = f"{path}.{name}" if path else name
        if name in data:
            kwargs[name] = coerce(sub, data[name], hints[name], f.metadata, source)
        elif f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            raise InputError(sub, None, "a value (this key is required)", source)
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if check is not None:
        check(path, source)
    return obj


def to_dict(obj: Any) -> Any:
    """Plain (JSON-able) form of a dataclass tree, with ``derived()`` values added."""
    if dataclasses.is_dataclass(obj):
        out = {f.name: to_dict(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
        derived = getattr(obj, "derived", None)
        if derived is not None:
            out.update({k: to_dict(v) for k, v in derived().items()})
        return out
    if isinstance(obj, (list, tuple)):
        return [to_dict(v) for v in obj]
    return obj


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def inputs_only(obj: Any) -> Any:
    """Plain form of a dataclass tree without derived values (what the hash is taken of).

    A field marked ``added`` (:func:`spec`) is left out while it holds its default.
    """
    if dataclasses.is_dataclass(obj):
        return {f.name: inputs_only(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if not (f.metadata.get("added") and getattr(obj, f.name) == _default(f))}
    if isinstance(obj, (list, tuple)):
        return [inputs_only(v) for v in obj]
    return obj
