"""Where the overburden sits when the probe starts: the loaded layer read back from the states.

The decks load the beads of the pile's top layer (:func:`taplab.workflow.overburden.top_layer`)
with the overburden, each with ~170 times its own buoyant weight in the reference window. Which
beads those are follows from the kept states by the same rule: the layer of the prepared pile
(tap 0) when the run kept it (``lid_reselect = false``, and every run recorded before the key),
else the layer of the pile before the last strong tap ahead of the probe. (The preparation
chooses its layer before its last relaxation, so the layer read from its kept state can differ
by a bead at the boundary: 56 read against 55 chosen on the reference window.)

Loaded beads chosen once sink through the pile under strong taps: after 120 of them on the
reference window, 34 and 44 unloaded beads lay above the median loaded one, and every bead the
gentle taps then moved by more than a tenth of a diameter was one of them (docs/results.md,
2026-12-17). :func:`loaded_layer` measures that, for the ``overburden`` control of
:mod:`taplab.analysis.controls`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from taplab.workflow import overburden
from taplab.workflow.errors import DataError
from taplab.workflow.rundata import RunData

#: The start of :func:`loaded_layer`'s reason when the run has no overburden to check.
NO_OVERBURDEN = "no overburden"


@dataclass(frozen=True)
class LoadedLayer:
    """The loaded beads at the probe's start (depths below the topmost centre, in diameters).

    Attributes
    ----------
    reselected
        Whether each strong tap re-selected the layer (else it is the prepared one).
    chosen_at
        The tap whose rest state the layer was chosen from (0: the prepared pile).
    n_loaded
        Beads carrying the overburden.
    depth_median_d, depth_max_d
        Median and largest depth of their centres below the topmost centre.
    unloaded_above
        Unloaded beads whose centre lies above the median loaded one's: a free surface
        the overburden does not reach.
    ids
        The loaded beads' ids (not in :meth:`as_dict`).
    """

    reselected: bool
    chosen_at: int
    n_loaded: int
    depth_median_d: float
    depth_max_d: float
    unloaded_above: int
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False,
                            compare=False)

    @property
    def unloaded_above_fraction(self) -> float:
        """``unloaded_above`` per loaded bead."""
        return self.unloaded_above / self.n_loaded

    def as_dict(self) -> dict[str, Any]:
        """The numbers, for fit.json."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "ids"}
        return {**out, "unloaded_above_fraction": self.unloaded_above_fraction}


def sorted_state(data: RunData, tap: int) -> tuple[np.ndarray, np.ndarray]:
    """Ids (ascending) and positions (m) of the kept state after ``tap``."""
    state = data.state(tap)
    ids = np.asarray(state.read("particles/id"))
    order = np.argsort(ids)
    return ids[order], np.asarray(state.read("particles/position"))[order]


def loaded_layer(data: RunData, probe_stage: str) -> tuple[LoadedLayer | None, str]:
    """The loaded layer when ``probe_stage``'s first tap starts.

    Returns
    -------
    layer, why
        ``None`` and the reason when the run has no overburden, no such stage, or lacks a
        kept state the answer needs (the state before the last strong tap ahead of the probe,
        the state before the probe); else the layer and ``""``.
    """
    params = data.params
    derived = params.get("scene", {})
    if not derived.get("lid_pressure_pa"):
        return None, NO_OVERBURDEN + " (a free surface)"
    cell = params.get("inputs", {}).get("scene", {}).get("cell", {})
    reselect = bool(cell.get("lid_reselect", False))  # absent: recorded before the key
    thickness = float(cell.get("lid_layer_diameters", 1.5)) * float(
        derived["beads"]["diameter_m"])
    taps = data.taps
    index = np.asarray(taps.get("index", []), dtype=int)
    stage = np.asarray(taps.get("stage", [])).astype(str)
    probe = index[stage == probe_stage]
    if probe.size == 0:
        return None, f"no {probe_stage} taps"
    first = int(probe.min())
    strong = index[np.isin(stage, overburden.RESELECTING_KINDS) & (index < first)]
    chosen = int(strong.max()) - 1 if reselect and strong.size else 0
    kept = set(data.kept_taps())
    missing = [t for t in (chosen, first - 1) if t not in kept]
    if missing:
        return None, f"no kept state after tap {missing[0]} to read the loaded layer from"
    try:
        ids0, pos0 = sorted_state(data, chosen)
        ids, pos = sorted_state(data, first - 1)
    except DataError as exc:  # a state linking to a segment file that is gone
        return None, str(exc)
    loaded_ids = ids0[overburden.top_layer(pos0[:, 2], thickness)]
    loaded = np.isin(ids, loaded_ids)
    if not loaded.any():
        return None, f"none of the beads loaded after tap {chosen} is in the state before the probe"
    z = pos[:, 2]
    d = float(derived["beads"]["diameter_m"])
    depth = (z.max() - z[loaded]) / d
    above = ~loaded & (z > np.median(z[loaded]))
    return LoadedLayer(reselected=reselect, chosen_at=chosen, n_loaded=int(loaded.sum()),
                       depth_median_d=float(np.median(depth)),
                       depth_max_d=float(depth.max()),
                       unloaded_above=int(above.sum()), ids=loaded_ids), ""
