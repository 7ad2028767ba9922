"""The per-tap table of a run as HDF5 datasets with units."""

from __future__ import annotations

from typing import Any

import numpy as np
from taplab.workflow import store

#: column -> (unit, description) of the /taps table in run.h5
TAP_COLUMNS: dict[str, tuple[str, str]] = {
    "index": ("1", "global tap number (1 = first tap of the protocol)"),
    "stage": ("1", "stage kind"),
    "stage_index": ("1", "stage position in the protocol"),
    "amplitude_m": ("m", "cell displacement amplitude"),
    "gamma": ("1", "peak acceleration of the commanded motion over g"),
    "steps": ("1", "DEM steps of the tap and its relaxation"),
    "kinetic_energy_J": ("J", "kinetic energy at rest after the tap"),
    "wall_load_N": ("N", "vertical force of the beads on the cell walls at rest"),
    "cell_z_m": ("m", "cell displacement at rest (0 after whole periods)"),
    "phi_surface": ("1", "packing fraction from the top-surface height"),
    "phi_bulk": ("1", "packing fraction in a bulk window"),
    "phi_com": ("1", "packing fraction of a uniform pile with the same centre of mass"),
    "sliding_fraction": ("1", "fraction of contacts that yielded in the tap (analyze)"),
    "loaded_beads": ("1", "beads carrying the overburden in the tap (NaN: no overburden, or "
                          "recorded before the count was)"),
    "quiet": ("1", "1 if the pile came to rest after the tap (kinetic energy below the quiet "
                   "threshold), 0 if the relaxation cap ended it"),
}


def taps_table(group: Any, records: list[dict[str, Any]]) -> None:
    """Write ``records`` (dicts as in summary.json) as one dataset per column."""
    for name, (unit, desc) in TAP_COLUMNS.items():
        vals = [r.get(name) for r in records]
        if name == "stage":
            data: Any = np.array([str(v) for v in vals], dtype=object)
        elif name in ("index", "stage_index", "steps"):
            data = np.array([int(v) for v in vals], dtype=np.int64)
        else:
            data = np.array([np.nan if v is None else float(v) for v in vals], dtype=float)
        store.put(group, name, data, unit, desc)
