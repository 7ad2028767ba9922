"""``taplab campaign run``: the missing packs of campaigns, run, analysed and recorded.

The choice of packs and their running are :mod:`taplab.workflow.campaign_schedule`'s; here each
finished pack is analysed, fitted and filed in the ledger
(:func:`taplab.analysis.pipeline.campaign_record.record_pack`) as soon as it finishes, so that
a campaign run killed later loses nothing that finished.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from pathlib import Path

from taplab.analysis.pipeline.campaign_record import record_pack
from taplab.workflow import campaign as cp
from taplab.workflow import campaign_schedule as cr
from taplab.workflow import ledger, replicas
from taplab.workflow.errors import InputError


def tasks_of(names: Sequence[str], ledger_root: Path, runs_root: Path, np_ranks: int,
             cell: str | None = None, pack: int | None = None
             ) -> tuple[list[cr.Task], list[ledger.Record]]:
    """The tasks of the campaigns named, in their run order, and every record read."""
    if pack is not None and cell is None:
        raise InputError("--pack", pack, "with --cell (one pack of one cell)")
    if cell is not None and len(names) != 1:
        raise InputError("--cell", cell, "with a single campaign")
    tasks, records = [], []
    for name in names:
        camp = cp.read(name)
        recs = ledger.read_records(ledger_root, camp.name)
        records += recs
        tasks += cr.missing(camp, recs, runs_root, np_ranks, cell, pack)
    return sorted(tasks, key=lambda t: t.order), records


def run_campaigns(names: Sequence[str], budget_s: float, ledger_root: Path, runs_root: Path,
                  np_ranks: int = 1, jobs: int | None = None, cell: str | None = None,
                  pack: int | None = None, overrun: bool = False,
                  say: Callable[[str], None] = print,
                  binary: str | None = None) -> cr.Schedule:
    """Run the missing packs of ``names`` within ``budget_s``; file a record for each.

    Parameters
    ----------
    names
        Campaign names or files; their packs compete by priority.
    budget_s
        Wall-clock seconds (:func:`taplab.workflow.campaign_schedule.parse_duration`).
    ledger_root, runs_root
        The ledger, and the root of the packs' run directories
        (``RUNS/CAMPAIGN/CELL/replica=K``).
    np_ranks, jobs
        Ranks per LIGGGHTS process, and processes at a time (default: as the cores hold).
    cell, pack
        One pack of one cell (a task of a job array): it runs even if recorded, and its record
        is compared with the one there.
    overrun
        Start packs whatever their estimate.
    """
    if jobs is not None and jobs < 1:
        raise InputError("--jobs", jobs, "an integer >= 1")
    if np_ranks < 1:
        raise InputError("--np", np_ranks, "an integer >= 1")
    tasks, _ = tasks_of(names, ledger_root, runs_root, np_ranks, cell, pack)
    records = ledger.read_all(ledger_root)  # the speed here is every campaign's
    cores = replicas.usable_cores()
    jobs = jobs if jobs is not None else max(1, cores // np_ranks)
    replicas.check_jobs(jobs, np_ranks, False, cores)

    def speed() -> float:
        return cr.speed_here(records, runs_root)[0]

    def on_done(task: cr.Task, run_dir: Path) -> ledger.Written:
        t0 = time.monotonic()
        written = record_pack(task.campaign, task.cell, task.pack, run_dir, ledger_root,
                              np_ranks)
        say(f"{task.name}: record {written.status}: {written.path} (analysed, fitted and "
            f"filed in {time.monotonic() - t0:.0f} s)"
            + (f" (differs from {written.other.name})" if written.other else ""))
        return written

    rate, where = cr.speed_here(records, runs_root)
    say(f"{len(tasks)} pack(s) to run; one LIGGGHTS process here: {rate:.3g} particle-steps/s "
        f"({where}); {jobs} at a time, budget {cr.hours(budget_s)}")
    return cr.run(tasks, budget_s, jobs, np_ranks, speed, on_done, overrun, say, binary)
