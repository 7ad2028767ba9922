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


#: The fitted taps, in words (``fit.json``'s ``compaction.taps``) and on the figure.
STRONG = ("strong taps before the probing stage", "strong taps, before the probe")
PROBE = ("the probing stage's taps (no strong taps before it)", "the probe's taps")


def compaction_taps(taps: dict[str, np.ndarray], stage: str | None
                    ) -> tuple[np.ndarray, str, str, str | None]:
    """The taps the compaction laws describe: the strong taps before the probing stage.

    Knight's law and the stretched exponential describe a pack compacted by taps from its
    preparation on; the null taps that rest it (amplitude 0), the probing stage's plateau and
    the strong taps of a reset after it are other processes. So the laws are fitted to the
    taps with an amplitude > 0 (without an ``amplitude_m`` column, of stages other than
    ``null``) before the first tap of ``stage``, when at least
    :data:`~taplab.analysis.fits.MIN_COMPACTION_POINTS` of them have a finite phi. A protocol
    without strong taps before its probe (a loose pack compacted, if at all, by the gentle
    taps themselves) has them fitted to the probing stage's first block of taps. Otherwise
    nothing is fitted: with fewer points a four-parameter law interpolates instead of being
    tested.

    Returns
    -------
    use, taps, short, why_not
        The mask of the taps to fit; what they are, in words (``fit.json``'s ``taps``) and
        shorter (the figure's legend); why nothing is fitted (``None`` when the mask has
        enough taps).
    """
    col = phi_column(taps)
    n = len(taps[col]) if col else 0
    finite = np.isfinite(np.asarray(taps[col], dtype=float)) if col else np.zeros(0, bool)
    names = np.asarray(taps.get("stage", np.array([stage] * n))).astype(str)
    probe = np.nonzero(names == stage)[0] if stage is not None else np.zeros(0, int)
    start = int(probe[0]) if probe.size else n
    before = np.arange(n) < start
    amp = np.asarray(taps["amplitude_m"], dtype=float) if "amplitude_m" in taps else None
    tapped = (amp > 0) if amp is not None and np.isfinite(amp).all() else names != "null"
    strong = before & tapped & finite
    need = fits.MIN_COMPACTION_POINTS
    if strong.sum() >= need:
        return strong, *STRONG, None
    if not strong.any() and probe.size:
        # the probing stage's first unbroken block: a later block (after a reset) is not it
        end = start + int(np.argmin(np.append(names[start:] == stage, False)))
        block = (np.arange(n) >= start) & (np.arange(n) < end) & finite
        if block.sum() >= need:
            return block, *PROBE, None
        return block, *PROBE, (f"only {int(block.sum())} probing taps and no strong taps "
                               f"before them: the compaction laws need {need}")
    return strong, *STRONG, (f"only {int(strong.sum())} strong taps before the probing stage: "
                             f"the compaction laws need {need}")


def fit_compaction(taps: dict[str, np.ndarray], stage: str | None, label: str
                   ) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Fit the compaction laws to phi(n) of the taps they describe (:func:`compaction_taps`).

    Knight's inverse-logarithmic law (:func:`taplab.analysis.fits.fit_knight`) and a
    stretched exponential (:func:`taplab.analysis.fits.fit_compaction_stretched`), on the
    strong taps before ``stage``; ``n`` is the global tap number (the first tap of the
    protocol is 1).

    Returns
    -------
    block, curve
        The JSON block of ``fit.json`` (``taps`` says which taps the laws describe,
        ``n_taps`` how many, ``n_range`` the first and last fitted; a law not fitted has
        ``success`` false and a ``message``) and the figure's curve (``None`` without a phi
        column): every tap's ``n`` and ``phi``, the fits, the fitted taps ``n_fit`` (the laws
        are drawn over their range only), ``fitted_to`` (those taps in words, for the legend)
        and ``note`` (why no law is drawn, or ``""``).
    """
    col = phi_column(taps)
    if col is None:
        return {"available": False, "message": "no phi column in /taps"}, None
    phi = np.asarray(taps[col], dtype=float)
    n_all = np.arange(1, len(phi) + 1, dtype=float)
    names = np.asarray(taps.get("stage", np.array([stage] * len(phi)))).astype(str)
    use, which, short, why_not = compaction_taps(taps, stage)
    n_fit = n_all[use] if why_not is None else n_all[:0]
    span = [int(n_fit.min()), int(n_fit.max())] if n_fit.size else None
    # the laws count the taps of the compaction they describe: from the protocol's first tap
    # for the strong taps, from the probe's first for a loose pack compacting under it (the
    # rest's null taps before it compact nothing)
    offset = float(n_fit.min() - 1) if n_fit.size and which == PROBE[0] else 0.0
    out: dict = {"column": col, "taps": which, "n_taps": int(use.sum()), "n_range": span,
                 "n_offset": offset}
    results = {}
    for key, fn in (("knight", fits.fit_knight), ("stretched", fits.fit_compaction_stretched)):
        if why_not is not None:
            out[key] = {"success": False, "message": why_not}
            continue
        try:
            r = fn(n_fit - offset, phi[use])
        except InputError as exc:
            out[key] = {"success": False, "message": str(exc)}
            continue
        results[key] = r
        out[key] = r.as_dict()
    first_probe = np.nonzero(names == stage)[0] if stage is not None else np.zeros(0, int)
    curve = {"n": n_all, "phi": phi, "label": f"{label} ({col})", "fits": results,
             "n_fit": n_fit, "n_offset": offset,
             "fitted_to": f"taps {span[0]}–{span[1]} ({short})" if span else "",
             "note": why_not or "",
             "n_probe": float(n_all[first_probe[0]]) if first_probe.size else None}
    return out, curve
