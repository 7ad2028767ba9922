"""A campaign's ledger from Python: :func:`open_campaign` and :class:`Campaign`.

A campaign (``taplab campaign``, docs/campaigns.md) files one record per finished pack in a
ledger committed with the code; its numbers need no run directory. This module reads the
records (:mod:`taplab.workflow.ledger`) and the report's numbers
(:func:`taplab.analysis.pipeline.campaign_report.report_numbers`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

from taplab.analysis.pipeline.campaign_packs import CellRecords, by_cell, pack_of_record
from taplab.analysis.pipeline.campaign_report import report_numbers
from taplab.analysis.pipeline.packs import fit_values
from taplab.tables import rows_frame, taps_frame
from taplab.workflow import campaign as cp
from taplab.workflow import ledger as lg
from taplab.workflow.errors import InputError

if TYPE_CHECKING:
    import pandas as pd


def open_campaign(name: str | os.PathLike[str], ledger: str | os.PathLike[str] | None = None,
                  np: int = 1) -> Campaign:
    """Open a campaign and its ledger.

    Parameters
    ----------
    name
        A shipped campaign's name or a campaign file (TOML).
    ledger
        The ledger directory; default ``$TAPLAB_LEDGER``, else ``./ledger``.
    np
        MPI ranks the packs ran on (the decks, hence which records a cell pools, depend
        on it).

    Raises
    ------
    InputError
        For an unknown campaign or a bad file (the field named), or a ledger directory that
        does not exist.
    """
    return Campaign(name, ledger, np)


class Campaign:
    """A campaign file and the records its ledger holds (see :func:`open_campaign`)."""

    def __init__(self, name: str | os.PathLike[str], ledger: str | os.PathLike[str] | None = None,
                 np: int = 1):
        if isinstance(name, bool) or not isinstance(name, str | os.PathLike):
            raise InputError("name", name, "a shipped campaign's name or a campaign file")
        if isinstance(np, bool) or not isinstance(np, int) or np < 1:
            raise InputError("np", np, "an integer >= 1")
        self.source = os.fspath(name)
        self.campaign = cp.read(self.source)
        self.ledger = lg.root_dir(ledger)
        self.np = np
        if not self.ledger.is_dir():
            raise InputError("ledger", str(self.ledger), "an existing ledger directory "
                             "(default: $TAPLAB_LEDGER, else ./ledger)")
        self._records: list[lg.Record] | None = None
        self._split: dict[str, CellRecords] = {}

    def __repr__(self) -> str:
        return (f"Campaign({self.name!r}, ledger={str(self.ledger)!r}, "
                f"records={len(self.all_records())})")

    @property
    def name(self) -> str:
        return self.campaign.name

    @property
    def description(self) -> str:
        return self.campaign.description

    @property
    def cells(self) -> list[str]:
        """The cells' names, in the file's order."""
        return [c.name for c in self.campaign.cells]

    # ------------------------------------------------------------------ records
    def all_records(self) -> list[lg.Record]:
        """Every record of the campaign in the ledger (read once; :meth:`refresh` rereads)."""
        if self._records is None:
            self._records = lg.read_records(self.ledger, self.name)
        return self._records

    def refresh(self) -> Campaign:
        """Read the ledger again on next use (after ``taplab campaign run``)."""
        self._records, self._split = None, {}
        return self

    def _cell(self, cell: str) -> CellRecords:
        if cell not in self.cells:
            raise InputError("cell", cell, f"a cell of campaign {self.name!r}: "
                             + ", ".join(self.cells))
        if cell not in self._split:
            today = lg.decks_digest(self.campaign.base_protocol(cell), self.np)
            self._split[cell] = by_cell(self.all_records(), cell, today)
        return self._split[cell]

    @property
    def records(self) -> pd.DataFrame:
        """One row per record: ``cell``, ``pack``, ``seed``, ``controls_passed``, ``F_avg``
        (mean F over the probing, gentle, taps), ``alpha``, ``beta``, ``x``,
        ``particle_steps``, ``liggghts_s`` [s], ``pooled`` (the report counts it: the decks
        most of its cell's records share, and not a second record of its pack), ``decks``,
        ``written_utc`` and the record's ``path``."""
        rows = []
        for cell in self.cells:
            split = self._cell(cell)
            pooled = {id(r) for r in split.pooled}
            for rec in sorted((r for r in self.all_records() if r.cell == cell),
                              key=lambda r: (r.pack, r.path.name)):
                d = rec.data
                v = fit_values(d["fit"])
                rows.append({
                    "cell": cell, "pack": rec.pack, "seed": d["seed"],
                    "controls_passed": rec.controls_passed,
                    "F_avg": pack_of_record(rec, speckle=False).F_avg,
                    "alpha": v["alpha"], "beta": v["beta"], "x": v["x"],
                    "n_particles": d["n_particles"], "gentle_taps": d["gentle_taps"],
                    "particle_steps": rec.particle_steps,
                    "liggghts_s": d["cost"].get("liggghts_s"),
                    "pooled": id(rec) in pooled, "decks": rec.decks[:8],
                    "written_utc": d.get("written_utc"), "path": str(rec.path)})
        return rows_frame(rows)

    def record(self, cell: str, pack: int) -> lg.Record:
        """The record of ``cell``'s pack ``pack`` that the report counts.

        Raises
        ------
        InputError
            For an unknown cell, or a pack without such a record (the message lists those
            with one).
        """
        split = self._cell(cell)
        for rec in split.pooled:
            if rec.pack == pack and not isinstance(pack, bool):
                return rec
        have = [r.pack for r in split.pooled]
        raise InputError("pack", pack, f"a pack of cell {cell!r} with a record: "
                         + (", ".join(map(str, have)) if have else "none yet"))

    def fit(self, cell: str, pack: int) -> dict[str, Any]:
        """The pack's fit (its run's ``fit.json`` as filed in its record)."""
        return self.record(cell, pack).data["fit"]

    def taps(self, cell: str, pack: int) -> pd.DataFrame:
        """The pack's per-tap table, as :attr:`taplab.Run.taps` gives a run's."""
        return taps_frame(self.record(cell, pack).data["taps"])

    def report(self) -> dict[str, Any]:
        """The numbers of ``taplab campaign report`` (``cells``, ``paired``, ...), as a dict."""
        out = report_numbers(self.source, Path(self.ledger), self.np)
        return {k: v for k, v in out.items() if not k.startswith("_")}
