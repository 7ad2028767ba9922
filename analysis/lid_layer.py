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
2026-12-17). :func:`measure` measures that from the arrays
(:func:`taplab.analysis.pipeline.readers.loaded_layer` reads them from a run), for the
``overburden`` control of :mod:`taplab.analysis.controls`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from taplab.workflow import overburden

#: The reason :func:`taplab.analysis.pipeline.readers.loaded_layer` gives for a run without an
#: overburden: nothing to check, a pass.
NO_OVERBURDEN = "no overburden (a free surface)"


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
        The ids of the beads chosen to carry it, also any no longer in the later state (not
        in :meth:`as_dict`).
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


def measure(chosen_ids: np.ndarray, chosen_z_m: np.ndarray, ids: np.ndarray, z_m: np.ndarray,
            thickness_m: float, diameter_m: float, reselected: bool, chosen_at: int
            ) -> LoadedLayer | None:
    """The loaded layer chosen from one rest state, seen in a later one.

    Parameters
    ----------
    chosen_ids, chosen_z_m
        Bead ids and heights (m) of the state the layer was chosen from (the decks' rule,
        :func:`taplab.workflow.overburden.top_layer`, with ``thickness_m``).
    ids, z_m
        The same of the state it is seen in (before the probe's first tap).
    diameter_m
        The mean bead diameter, the unit of the depths.
    reselected, chosen_at
        Recorded as they are (:class:`LoadedLayer`).

    Returns
    -------
    LoadedLayer or None
        ``None`` when none of the chosen beads is in the later state.
    """
    loaded_ids = np.asarray(chosen_ids)[overburden.top_layer(chosen_z_m, thickness_m)]
    loaded = np.isin(ids, loaded_ids)
    if not loaded.any():
        return None
    z = np.asarray(z_m, dtype=float)
    depth = (z.max() - z[loaded]) / diameter_m
    above = ~loaded & (z > np.median(z[loaded]))
    return LoadedLayer(reselected=reselected, chosen_at=chosen_at, n_loaded=int(loaded.sum()),
                       depth_median_d=float(np.median(depth)), depth_max_d=float(depth.max()),
                       unloaded_above=int(above.sum()), ids=loaded_ids)
