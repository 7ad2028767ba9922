"""From the dumps of one LIGGGHTS segment to its ``states.h5`` and per-tap records.

A segment's kept rest states are parsed once (streaming readers of ``taplab.workflow.dumps``),
written to ``SEGMENT/states.h5`` atomically, and the text dumps are then removed unless asked
to keep them: nothing downstream reads them again.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np
from taplab.workflow import dumps, layout, overburden, store
from taplab.workflow.errors import SimulationError
from taplab.workflow.packing import Window, phi_bulk, phi_surface

_DUMP_RE = re.compile(r"(particles|pairs|walls)_(\d+)\.dump$")

_PARTICLE_UNITS = {"id": "1", "type": "1", "position": "m", "radius": "m", "velocity": "m/s",
                   "loaded": "1"}
_PAIR_UNITS = {"id_i": "1", "id_j": "1", "periodic": "1", "pos_i": "m", "pos_j": "m",
               "force": "N", "force_normal": "N", "force_tangential": "N", "history": "m",
               "overlap": "m"}
_WALL_UNITS = {"id_mesh": "1", "id_triangle": "1", "id_particle": "1", "pos_contact": "m",
               "pos_particle": "m", "force": "N", "force_normal": "N", "force_tangential": "N",
               "history": "m", "overlap": "m"}


def kept_dumps(dump_dir: Path) -> dict[int, dict[str, Path]]:
    """Dump files of a segment by tap: {tap: {"particles": path, "pairs": ..., "walls": ...}}."""
    out: dict[int, dict[str, Path]] = {}
    if dump_dir.is_dir():
        for p in sorted(dump_dir.iterdir()):
            m = _DUMP_RE.match(p.name)
            if m:
                out.setdefault(int(m.group(2)), {})[m.group(1)] = p
    return out


def _write_group(group: Any, columns: dict[str, np.ndarray], units: dict[str, str]) -> None:
    for name, arr in columns.items():
        store.put(group, name, arr, units.get(name, "1"))


def ingest_segment(seg_dir: Path, window: Window, stage: str, dt: float,
                   max_overlap_ratio: float = 0.05, keep_dumps: bool = False
                   ) -> dict[int, dict[str, Any]]:
    """Parse a finished segment's dumps into ``seg_dir/states.h5``; return per-tap facts.

    Parameters
    ----------
    seg_dir
        The segment directory (holds ``dumps/``).
    window
        Window geometry for the packing fractions.
    stage
        Stage name, stored as an attribute of each state.
    dt
        Time step (s), to store the simulated time of each state.
    max_overlap_ratio
        A kept contact state whose largest overlap exceeds this fraction of the smaller radius
        means the contact stiffness was too low or the run blew up: the run is stopped.
    keep_dumps
        Keep the text dumps after ingestion.

    Returns
    -------
    dict
        {tap: {"phi_surface", "phi_bulk", "kept_particles", "kept_contacts",
        "max_overlap_ratio", "n_contacts"}} for every kept tap.
    """
    import h5py

    files = kept_dumps(seg_dir / "dumps")
    facts: dict[int, dict[str, Any]] = {}
    with store.atomic_path(seg_dir / "states.h5") as tmp, h5py.File(tmp, "w") as h5:
        for tap, kinds in sorted(files.items()):
            grp = h5.require_group(layout.state_key(tap))
            info: dict[str, Any] = {"kept_particles": False, "kept_contacts": False}
            radius_by_id = None
            if "particles" in kinds:
                snap = dumps.read_custom(kinds["particles"])
                cols = {k: snap[k] for k in ("id", "type", "position", "radius", "velocity")
                        if k in snap}
                if overburden.LOADED_COLUMN in snap:  # 1 for a bead carrying the overburden
                    cols["loaded"] = np.rint(snap[overburden.LOADED_COLUMN]).astype(np.int8)
                order = np.argsort(cols["id"])
                cols = {k: v[order] for k, v in cols.items()}
                _write_group(grp.require_group("particles"), cols, _PARTICLE_UNITS)
                grp.attrs.update(tap=tap, stage=stage, timestep=snap.timestep,
                                 time_s=snap.timestep * dt)
                info.update(kept_particles=True,
                            phi_surface=phi_surface(cols["position"], cols["radius"], window),
                            phi_bulk=phi_bulk(cols["position"], cols["radius"], window))
                radius_by_id = (cols["id"], cols["radius"])  # ids sorted above
            for kind, units in (("pairs", _PAIR_UNITS), ("walls", _WALL_UNITS)):
                if kind not in kinds:
                    continue
                snap = dumps.read_local(kinds[kind], kind="pair" if kind == "pairs" else "wall",
                                        keywords=dumps.PAIR_KEYWORDS)
                _write_group(grp.require_group(kind), snap.columns, units)
                grp.attrs.update(tap=tap, stage=stage, timestep=snap.timestep,
                                 time_s=snap.timestep * dt)
                info["kept_contacts"] = True
                if kind == "pairs":
                    info["n_contacts"] = len(snap)
                    if len(snap) and radius_by_id is not None:
                        ids, rad = radius_by_id
                        ri = rad[np.searchsorted(ids, snap["id_i"])]
                        rj = rad[np.searchsorted(ids, snap["id_j"])]
                        ratio = float(np.max(snap["overlap"] / np.minimum(ri, rj)))
                        info["max_overlap_ratio"] = ratio
                        if ratio > max_overlap_ratio:
                            raise SimulationError(
                                f"largest bead overlap is {ratio:.3g} of a radius (limit "
                                f"{max_overlap_ratio:g}): the beads are too soft for the load "
                                "or the run blew up", stage=stage, tap=tap)
            facts[tap] = info
    if not keep_dumps:
        for kinds in files.values():
            for p in kinds.values():
                p.unlink(missing_ok=True)
    return facts


def phi_from_com(zcm: float, bead_volume: float, window: Window) -> float:
    """Packing fraction of a uniform pile whose centre of mass sits at ``zcm`` above the floor.

    A uniform pile of height h has its centre of mass at h/2; cheap to monitor at every tap
    from LIGGGHTS itself, whatever states are kept.
    """
    h = 2.0 * (zcm - window.floor)
    return bead_volume / (window.lx * window.ly * h) if h > 0 else math.nan
