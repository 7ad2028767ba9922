"""Groups of ``run.h5`` read lazily: :class:`Group`, and :class:`StateView` for a kept state.

They wrap the open ``h5py`` objects :class:`~taplab.workflow.rundata.RunData` hands out, read
one dataset at a time, and name the file and the group in every error.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from taplab.workflow import layout
from taplab.workflow.errors import DataError


def text(v: object) -> str:
    """An HDF5 string attribute or value as ``str``."""
    return v.decode() if isinstance(v, bytes) else str(v)


def plain(value: Any) -> Any:
    """An HDF5 attribute as a plain Python value (bytes decoded, numpy scalars unwrapped)."""
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.generic):
        return value.item()
    return value


def _box_from(attrs: Any) -> np.ndarray | None:
    """(3, 2) box bounds from a ``box`` attribute ((3, 2) or (2, 3)) or ``box_lo``/``box_hi``."""
    if "box" in attrs:
        b = np.asarray(attrs["box"], dtype=float)
        if b.shape == (3, 2):
            return b
        if b.shape == (2, 3):
            return b.T
    if "box_lo" in attrs and "box_hi" in attrs:
        return np.stack([np.asarray(attrs["box_lo"], float), np.asarray(attrs["box_hi"], float)],
                        axis=1)
    return None


class Group:
    """A group of ``run.h5``, read lazily: its attributes and datasets as numpy arrays.

    Parameters
    ----------
    node
        The open ``h5py.Group``.
    where
        How error messages name it (e.g. ``"state 000005"``).
    filename
        The file, for error messages.
    """

    def __init__(self, node: Any, where: str, filename: Path):
        self._node = node
        self.where = where
        self.filename = filename

    @property
    def attrs(self) -> dict[str, Any]:
        """Attributes, with bytes decoded and numpy scalars as Python numbers."""
        return {k: plain(v) for k, v in self._node.attrs.items()}

    def __contains__(self, path: str) -> bool:
        return path in self._node

    def keys(self) -> list[str]:
        """Names of the members (datasets and groups) directly below."""
        return list(self._node.keys())

    def is_group(self, path: str) -> bool:
        """Whether ``path`` exists below and is a group."""
        return path in self._node and hasattr(self._node[path], "keys")

    def read(self, path: str) -> np.ndarray:
        """The dataset ``path`` below this group; a :class:`DataError` naming it if absent."""
        try:
            ds = self._node[path]
        except KeyError:
            raise DataError(f"{self.filename}: {self.where} has no dataset {path}") from None
        return ds[()]

    def get(self, path: str) -> np.ndarray | None:
        """The dataset ``path``, or ``None`` if there is none."""
        if path not in self._node or hasattr(self._node[path], "keys"):
            return None
        return self._node[path][()]

    def columns(self, path: str) -> dict[str, np.ndarray] | None:
        """Every dataset of the sub-group ``path`` by name, or ``None`` without that group."""
        if not self.is_group(path):
            return None
        return {k: np.asarray(v[()]) for k, v in self._node[path].items()}

    def group(self, path: str) -> Group | None:
        """The sub-group ``path``, or ``None``."""
        if not self.is_group(path):
            return None
        return Group(self._node[path], f"{self.where}/{path}", self.filename)


class StateView(Group):
    """One kept rest state ``/states/TTTTTT`` (groups ``particles``, ``pairs``, ``walls``).

    Attributes
    ----------
    key
        The tap number its group is named by.
    tap
        Its ``tap`` attribute (the key when absent).
    stage
        Name of the stage that produced it (attribute ``stage``; ``""`` if absent).
    """

    def __init__(self, node: Any, key: int, filename: Path):
        super().__init__(node, f"state {layout.tap_name(key)}", filename)
        self.key = key
        attrs = node.attrs
        self.tap = int(attrs.get("tap", key))
        self.stage = text(attrs.get("stage", ""))

    def box(self) -> np.ndarray | None:
        """(3, 2) box bounds recorded with the state, its particles or the file; else None."""
        for where in (self._node.attrs, self._node["particles"].attrs
                      if self.is_group("particles") else {}, self._node.file.attrs):
            box = _box_from(where)
            if box is not None:
                return box
        return None
