"""Streaming readers for LIGGGHTS text dumps: contact computes (``dump local``), ``dump custom``.

Both readers are generators that hold one snapshot in memory at a time, so a dump of any
length is read with memory bounded by its largest snapshot. Files ending in ``.gz`` are read
through gzip. This module gathers the public names of

- :mod:`taplab.workflow.dump_text`: the snapshot container, headers, numeric blocks, errors;
- :mod:`taplab.workflow.dump_columns`: the column layout of ``compute pair/gran/local`` and
  ``wall/gran/local`` (LIGGGHTS' fixed internal order, whatever the keyword order) and the
  ``c_ID[k]`` names of a dump's header;
- :mod:`taplab.workflow.dump_local`: the contact reader, its kind detection and data checks;
- :mod:`taplab.workflow.dump_custom`: the per-atom reader.

Units are those of the run (taplab runs are SI: m, N, m/s).
"""

from __future__ import annotations

import numpy as np
from taplab.workflow.dump_columns import (
    DEFAULT_KEYWORDS,
    KEYWORD_ORDER,
    PAIR_KEYWORDS,
    WALL_KEYWORDS,
    ComputeLayout,
    Field,
    compute_layout,
    header_columns,
    local_layout,
    parse_keywords,
)
from taplab.workflow.dump_custom import iter_custom, read_custom
from taplab.workflow.dump_local import check_local, detect_kind, iter_local, read_local
from taplab.workflow.dump_text import Snapshot, TruncatedDumpError, open_text

__all__ = [
    "DEFAULT_KEYWORDS", "KEYWORD_ORDER", "PAIR_KEYWORDS", "WALL_KEYWORDS", "ComputeLayout",
    "Field", "Snapshot", "TruncatedDumpError", "check_local", "columns_frame",
    "compute_layout", "detect_kind", "header_columns", "iter_custom", "iter_local",
    "local_layout", "open_text", "parse_keywords", "read_custom", "read_local",
]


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
