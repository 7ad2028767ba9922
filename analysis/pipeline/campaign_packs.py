"""Packs from ledger records: a campaign's cells as sets of packs, without run directories.

A record (:mod:`taplab.analysis.pipeline.campaign_record`) holds a pack's per-tap table, its
``fit.json`` and its probe's speckle table. :func:`pack_of_record` turns it into the same
:class:`~taplab.analysis.pipeline.packs.Pack` a run directory gives, so that a cell is
aggregated by :func:`taplab.analysis.pipeline.pack_set.summarise` as a replica set is.
:func:`speckle_again` recomputes the speckle from the record's rest states with another probe
or other optics.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from taplab.analysis import aging, dws
from taplab.analysis.pipeline.fit import aging_block
from taplab.analysis.pipeline.packs import Pack, pack_of_rows, with_fit
from taplab.workflow import ledger
from taplab.workflow.errors import DataError, InputError


def speckle_of(rec: ledger.Record, arrays: dict[str, Any] | None = None
               ) -> aging.AgingResult:
    """The record's speckle table as an aging analysis, its fits made again from it."""
    a = arrays if arrays is not None else rec.arrays()
    attrs = a["attrs"]
    try:
        optics = dws.Optics(**json.loads(attrs["optics_json"]))
        p = json.loads(attrs["probe_json"])
        probe = dws.ProbeVolume(p["relative_height"], p["thickness_d"], p["wall_margin_d"])
        X_err = np.asarray(a["speckle/X_err"], float)
        res = aging.AgingResult(
            str(attrs["stage"]), optics, probe, str(attrs["method"]),
            np.asarray(a["speckle/tw"], np.int64), np.asarray(a["speckle/lag"], np.int64),
            np.asarray(a["speckle/g"], float), np.asarray(a["speckle/g_err"], float),
            np.asarray(a["speckle/X"], float), np.asarray(a["speckle/msd"], float),
            np.asarray(a["speckle/n_particles"], np.int64),
            float(attrs["period_x_m"]) or None, n_states=int(attrs["n_states"]),
            displacement_scale=float(attrs["displacement_scale"]),
            X_err=None if np.isnan(X_err).all() else X_err)
    except (KeyError, TypeError, ValueError) as exc:
        raise DataError(f"{rec.arrays_path}: its speckle table is incomplete ({exc})") from None
    return aging.fit_aging(res)


def rest_states(rec: ledger.Record, arrays: dict[str, Any] | None = None
                ) -> list[tuple[int, aging.RestState]]:
    """The rest states the record's probe read, as ``[(t_w, state)]``.

    Raises
    ------
    DataError
        When the record kept no states (beads were lost between them).
    """
    a = arrays if arrays is not None else rec.arrays()
    if "rest_states/displacement" not in a:
        raise DataError(f"{rec.arrays_path}: no rest states kept (only the speckle table)")
    ref = np.asarray(a["rest_states/reference_position"], float)
    disp = np.asarray(a["rest_states/displacement"])
    boxes = a.get("rest_states/box")
    stage = str(a["attrs"]["stage"])
    out = []
    for k, (tw, tap) in enumerate(zip(a["rest_states/t_w"], a["rest_states/tap"], strict=True)):
        box = None if boxes is None else np.asarray(boxes[k], float)
        out.append((int(tw), aging.RestState(int(tap), stage, np.asarray(a["rest_states/ids"],
                                                                          np.int64),
                                             ref + disp[k].astype(float),
                                             np.asarray(a["rest_states/radius"], float), box)))
    return out


def speckle_again(rec: ledger.Record, optics: dws.Optics | None = None,
                  probe: dws.ProbeVolume | None = None, method: str | None = None
                  ) -> aging.AgingResult:
    """The speckle of a record's pack computed again from its rest states (another probe,
    other optics), as ``taplab fit`` would from the run directory."""
    a = rec.arrays()
    pairs = rest_states(rec, a)
    attrs = a["attrs"]
    periodic = rec.data.get("periodic") or [True, False]
    period = float(attrs["period_x_m"]) or None
    return aging.analyse(pairs, str(attrs["stage"]), optics, probe,
                         aging.lateral_period(pairs, None, period) if periodic[0] else None,
                         bool(periodic[1]), method or str(attrs["method"]),
                         float(attrs["displacement_scale"]))


def pack_of_record(rec: ledger.Record, speckle: bool = True,
                   probe: dws.ProbeVolume | None = None, optics: dws.Optics | None = None
                   ) -> Pack:
    """A record as a :class:`Pack` (with its speckle table when ``speckle``).

    With ``probe`` or ``optics`` the speckle is computed again from the record's rest states
    (:func:`speckle_again`) and the fit's alpha, beta and tau are replaced by that probe's;
    the controls stay the record's. A record without rest states keeps its own, with a note.
    """
    d = rec.data
    pack = pack_of_rows(d["taps"], None, d.get("probing_stage") or d["fit"].get("stage"),
                        d.get("initial"), status="complete", n_particles=d["n_particles"],
                        replica=d["pack"], label=f"pack={d['pack']}")
    fit, res = d["fit"], None
    if probe is not None or optics is not None:
        try:
            res = speckle_again(rec, optics, probe)
        except DataError as exc:
            pack.notes.append(f"{rec.path.name}: its own probe kept ({exc})")
        else:
            used = res.probe
            fit = {**fit, **aging_block(res), "optics": res.optics.as_dict(),
                   "probe": {"relative_height": used.relative_height,
                             "thickness_d": used.thickness_d,
                             "wall_margin_d": used.wall_margin_d,
                             "n_particles_min": int(res.n_particles.min()),
                             "n_particles_max": int(res.n_particles.max())}}
    if res is None and speckle:
        res = speckle_of(rec)
    return with_fit(pack, fit, res, None, d["seed"])


@dataclass
class CellRecords:
    """A cell's records, split by the decks they ran on.

    ``pooled`` are the records a cell's statistics use: those on the decks most of its
    records share (ties: today's code's decks, else the newest), one per pack (a second
    record of a pack that differs is ``duplicates``); ``others`` are on other decks.
    """

    cell: str
    pooled: list[ledger.Record]
    others: list[ledger.Record]
    duplicates: list[ledger.Record]
    decks: str | None
    decks_counts: dict[str, int]

    @property
    def mixed(self) -> bool:
        return len(self.decks_counts) > 1


def by_cell(records: Sequence[ledger.Record], cell: str, today: str | None = None,
            today_mesh: str | None = None) -> CellRecords:
    """Split a cell's records (:class:`CellRecords`); ``today`` and ``today_mesh`` are the
    digests of today's decks and mesh, which win a tie."""
    mine = [r for r in records if r.cell == cell]
    firsts = [r for r in mine if not r.duplicate]
    counts = Counter(r.decks for r in firsts)
    if not counts:
        return CellRecords(cell, [], [], [r for r in mine if r.duplicate], None, {})
    top = max(counts.values())
    tied = [k for k, v in counts.items() if v == top]
    newest = max(firsts, key=lambda r: r.data.get("written_utc") or "").decks
    decks = today if today in tied else newest if newest in tied else sorted(tied)[0]
    group = [r for r in firsts if r.decks == decks]
    # the walls are keyed apart (records made before that have no mesh digest: any will do)
    meshes = Counter(r.mesh for r in group if r.mesh is not None)
    mesh = (today_mesh if today_mesh in meshes else meshes.most_common(1)[0][0]
            if meshes else None)
    pooled = sorted((r for r in group if r.ran_on(decks, mesh)), key=lambda r: r.pack)
    return CellRecords(cell, pooled, [r for r in firsts if r not in pooled],
                       [r for r in mine if r.duplicate], decks, dict(counts))


def check_probe_options(height: float, thickness: float, margin: float) -> dws.ProbeVolume:
    """A probe slab from command-line numbers, or an :class:`InputError` naming the option."""
    if not 0 < height < 1:
        raise InputError("--probe-height", height, "a fraction of the pile height in (0, 1)")
    if not thickness > 0:
        raise InputError("--probe-thickness", thickness, "> 0 bead diameters")
    if not margin >= 0:
        raise InputError("--wall-margin", margin, ">= 0 bead diameters")
    return dws.ProbeVolume(height, thickness, margin)
