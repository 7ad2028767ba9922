"""Where the overburden sits when the probe starts: the loaded layer read back from the states.

The decks load the beads of the pile's top layer (:func:`taplab.workflow.overburden.top_layer`)
with the overburden, each with ~170 times its own buoyant weight in the reference window. Which
beads those are, each kept state says itself: its ``particles/loaded`` column is LIGGGHTS' own
group (:data:`taplab.workflow.overburden.LOADED_COLUMN`). States recorded before that column
are read by the decks' rule: the layer of the prepared pile (tap 0) when the run kept it
(``lid_reselect = false``, and every run recorded before the key), else the layer of the pile
before the last strong tap ahead of the probe. (The preparation chooses its layer before its
last relaxation, so the rule applied to its kept state can differ from the group by a bead at
the boundary: 56 read against 55 chosen on the reference window; the column has no such error.)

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


#: How a layer was read: LIGGGHTS' group as dumped, or re-derived by the decks' rule.
SOURCES = ("dumped", "rule")


@dataclass(frozen=True)
class LoadedLayer:
    """The loaded beads at the probe's start (depths below the topmost centre, in diameters).

    Attributes
    ----------
    reselected
        Whether each strong tap re-selected the layer (else it is the prepared one).
    chosen_at
        The tap whose rest state the layer was chosen from (0: the prepared pile).
    source
        One of :data:`SOURCES`: ``"dumped"`` when the state's ``particles/loaded`` column
        gave the beads, ``"rule"`` when they were re-derived from the state ``chosen_at``.
    n_loaded
        Beads carrying the overburden.
    depth_median_d, depth_max_d
        Median and largest depth of their centres below the topmost centre.
    unloaded_above
        Unloaded beads whose centre lies above the median loaded one's: a free surface
        the overburden does not reach.
    ids, above_ids
        The ids of the loaded beads, and of the unloaded ones above their median (not in
        :meth:`as_dict`).
    """

    reselected: bool
    chosen_at: int
    source: str
    n_loaded: int
    depth_median_d: float
    depth_max_d: float
    unloaded_above: int
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False,
                            compare=False)
    above_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, int), repr=False,
                                  compare=False)

    @property
    def unloaded_above_fraction(self) -> float:
        """``unloaded_above`` per loaded bead."""
        return self.unloaded_above / self.n_loaded

    def as_dict(self) -> dict[str, Any]:
        """The numbers, for fit.json."""
        out = {f.name: getattr(self, f.name) for f in fields(self)
               if f.name not in ("ids", "above_ids")}
        return {**out, "unloaded_above_fraction": self.unloaded_above_fraction}


def by_rule(chosen_ids: np.ndarray, chosen_z_m: np.ndarray, thickness_m: float,
            ids: np.ndarray) -> np.ndarray:
    """Which of the beads ``ids`` the decks' rule loaded in an earlier rest state.

    Parameters
    ----------
    chosen_ids, chosen_z_m
        Bead ids and heights (m) of the state the layer was chosen from
        (:func:`taplab.workflow.overburden.top_layer` with ``thickness_m``).
    ids
        The ids of the state the layer is seen in.

    Returns
    -------
    numpy.ndarray
        Boolean mask over ``ids``.
    """
    loaded_ids = np.asarray(chosen_ids)[overburden.top_layer(chosen_z_m, thickness_m)]
    return np.isin(ids, loaded_ids)


def measure(ids: np.ndarray, z_m: np.ndarray, loaded: np.ndarray, diameter_m: float,
            reselected: bool, chosen_at: int, source: str) -> LoadedLayer | None:
    """Where the loaded beads of one rest state lie.

    Parameters
    ----------
    ids, z_m
        Bead ids and heights (m) of the state (before the probe's first tap).
    loaded
        Boolean mask over ``ids``: the beads carrying the overburden (the state's own
        ``particles/loaded`` column, or :func:`by_rule`).
    diameter_m
        The mean bead diameter, the unit of the depths.
    reselected, chosen_at, source
        Recorded as they are (:class:`LoadedLayer`).

    Returns
    -------
    LoadedLayer or None
        ``None`` when no bead is loaded.
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, not {source!r}")
    ids = np.asarray(ids)
    loaded = np.asarray(loaded, dtype=bool)
    if not loaded.any():
        return None
    z = np.asarray(z_m, dtype=float)
    depth = (z.max() - z[loaded]) / diameter_m
    above = ~loaded & (z > np.median(z[loaded]))
    return LoadedLayer(reselected=reselected, chosen_at=chosen_at, source=source,
                       n_loaded=int(loaded.sum()), depth_median_d=float(np.median(depth)),
                       depth_max_d=float(depth.max()), unloaded_above=int(above.sum()),
                       ids=ids[loaded], above_ids=ids[above])
