"""Compaction under tapping: the laws fitted to phi(n), and phi_s where the probing starts.

Works on the per-tap table of a run (columns ``stage`` and ``phi_bulk`` or ``phi_surface``,
one row per tap in order), as :attr:`taplab.workflow.rundata.RunData.taps` gives it.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from taplab.analysis import fits
from taplab.workflow.errors import InputError


def phi_column(taps: dict[str, np.ndarray]) -> str | None:
    """The packing-fraction column of a tap table: ``phi_bulk``, else ``phi_surface``."""
    return "phi_bulk" if "phi_bulk" in taps else "phi_surface" if "phi_surface" in taps else None


#: The packing-fraction gauges of a tap table, as :func:`phi_s_gauges` reports them.
GAUGES = ("phi_bulk", "phi_surface", "phi_com")


def phi_s(taps: dict[str, np.ndarray], stage: str, initial: dict | None = None,
          col: str | None = None) -> float | None:
    """Packing fraction reached when the probing stage starts.

    If the probing stage is the first one (no strong taps), that is the prepared pack's,
    ``initial`` (summary.json), when known. ``col`` is the gauge (a column of the tap table);
    default :func:`phi_column`.
    """
    col = col or phi_column(taps)
    if col is None or col not in taps or "stage" not in taps:
        return None
    st = np.asarray(taps["stage"]) == stage
    idx = np.nonzero(st)[0]
    if idx.size == 0:
        return None
    if idx[0] == 0 and initial and initial.get(col) is not None:
        return float(initial[col])
    i = idx[0] - 1 if idx[0] > 0 else idx[0]
    v = float(np.asarray(taps[col])[i])
    return v if np.isfinite(v) else None


def phi_s_gauges(taps: dict[str, np.ndarray], stage: str, initial: dict | None = None
                 ) -> dict[str, float | None]:
    """phi_s by each gauge of :data:`GAUGES` the tap table holds (``None`` where it has none).

    The three measure different things: the bulk box is a few dozen bead volumes on a small
    window and its top follows the surface; the top surface is the experiment's camera; the
    centre of mass counts every bead, the sparse layers at floor and walls included.
    """
    return {g: phi_s(taps, stage, initial, g) for g in GAUGES}


def fit_compaction(taps: dict[str, np.ndarray], stage: str | None, label: str
                   ) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Fit the compaction laws to phi(n) of the taps before the probing stage (or all).

    Knight's inverse-logarithmic law (:func:`taplab.analysis.fits.fit_knight`) and a
    stretched exponential (:func:`taplab.analysis.fits.fit_compaction_stretched`), on the
    taps before ``stage`` when there are at least
    :data:`~taplab.analysis.fits.MIN_COMPACTION_POINTS` of them, else on all.

    Returns
    -------
    block, curve
        The JSON block of ``fit.json`` and the figure's curve (``None`` without a phi
        column).
    """
    col = phi_column(taps)
    if col is None:
        return {"available": False, "message": "no phi column in /taps"}, None
    phi = np.asarray(taps[col], dtype=float)
    n_all = np.arange(1, len(phi) + 1, dtype=float)
    names = np.asarray(taps.get("stage", np.array([stage] * len(phi)))).astype(str)
    pre = names != stage
    use = pre if pre.sum() >= fits.MIN_COMPACTION_POINTS else np.ones(len(phi), bool)
    use &= np.isfinite(phi)
    out: dict = {"column": col, "taps": "before the probing stage" if use is pre else "all",
                 "n_taps": int(use.sum())}
    results = {}
    for key, fn in (("knight", fits.fit_knight), ("stretched", fits.fit_compaction_stretched)):
        try:
            r = fn(n_all[use], phi[use])
        except InputError as exc:
            out[key] = {"success": False, "message": str(exc)}
            continue
        results[key] = r
        out[key] = r.as_dict()
    first_probe = np.nonzero(~pre)[0]
    curve = {"n": n_all, "phi": phi, "label": f"{label} ({col})", "fits": results,
             "n_fit": n_all[use], "n_probe": float(n_all[first_probe[0]])
             if first_probe.size else None}
    return out, curve
