"""Which packs of a campaign to run next, how long they take here, and running them.

The packs missing from the ledger (none of their records is on the decks today's code
renders: :func:`taplab.workflow.ledger.decks_digest`) are run by their cells' priority, then
pack number, then the cell's place in its file, as many side by side as the cores hold. A pack
is started only when the time it is estimated to take fits what is left of the budget: its
particle-steps (its cell's records', else the protocol's plan,
:func:`~taplab.workflow.campaign.planned_particle_steps`), less what its run directory already
holds, over the speed of one LIGGGHTS process measured on this machine
(:func:`speed_here`). A pack under way runs to its end; a pack killed resumes from its run
directory next time (``RUNS/CAMPAIGN/CELL/replica=K``), and a pack whose run directory is gone
is rerun.

What is done with a finished pack (analysis, fit, the record) is the caller's
``on_done(task, run_dir)``: the physics lives in ``taplab.analysis``.
"""

from __future__ import annotations

import re
import statistics
import time
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from taplab.workflow import campaign as cp
from taplab.workflow import ledger, provenance, stagecache, store
from taplab.workflow.derived import RECORD
from taplab.workflow.errors import InputError, TaplabError
from taplab.workflow.layout import SUMMARY
from taplab.workflow.protocol import Protocol
from taplab.workflow.runner import Runner, RunOptions

#: Particle-steps per second of one LIGGGHTS process assumed when nothing was measured: the
#: slowest seen on these machines (docs/campaigns.md); the first finished segment replaces it.
NOMINAL_SPEED = 1.0e6


@dataclass
class Task:
    """One pack to run: where, what, and what it is estimated to cost."""

    campaign: cp.Campaign
    cell: cp.Cell
    pack: int
    proto: Protocol
    out: Path
    decks: str
    particle_steps: float  # the whole pack's, estimated
    done_steps: float = 0.0  # what its run directory already holds
    estimate: str = "plan"  # "records" or "plan"
    finished: bool = False  # its run directory holds a complete run: only the record is left

    @property
    def left_steps(self) -> float:
        return 0.0 if self.finished else max(0.0, self.particle_steps - self.done_steps)

    @property
    def name(self) -> str:
        return f"{self.campaign.name}/{self.cell.name}/pack={self.pack}"

    @property
    def order(self) -> tuple[int, bool, int, int]:
        # a finished run only needs its record: it goes first within its priority
        return (self.cell.priority, not self.finished, self.pack,
                self.campaign.index(self.cell.name))


def parse_duration(text: str) -> float:
    """Seconds in ``90m``, ``8h``, ``1h30m``, ``2.5h``, ``3600s`` or ``3600``.

    Raises
    ------
    InputError
        Naming ``--budget`` for anything else, or a duration that is not > 0.
    """
    s = str(text).strip().lower()
    parts = re.fullmatch(r"(?:(\d+(?:\.\d+)?)d)?(?:(\d+(?:\.\d+)?)h)?(?:(\d+(?:\.\d+)?)m)?"
                         r"(?:(\d+(?:\.\d+)?)s?)?", s) if s else None
    # a bare number after a unit ("1h30") is ambiguous: minutes or seconds?
    bare_after_unit = parts is not None and parts.group(4) and not s.endswith("s") and any(
        parts.group(k) for k in (1, 2, 3))
    if parts is None or not any(parts.groups()) or bare_after_unit:
        raise InputError("--budget", text, "a duration such as 90m, 8h, 1h30m, 2.5h or 3600s")
    d, h, m, sec = (float(g) if g else 0.0 for g in parts.groups())
    total = 86400 * d + 3600 * h + 60 * m + sec
    if total <= 0:
        raise InputError("--budget", text, "a duration > 0")
    return total


def _steps_of_segments(records: Iterable[Path], n_particles: int) -> float:
    total = 0.0
    for rec in records:
        try:
            taps = store.read_json(rec).get("taps", [])
        except (OSError, ValueError):
            continue
        total += sum(t.get("steps", 0) for t in taps if t.get("index", 0) > 0)
    return float(n_particles) * total


def done_in_run_dir(out: Path, n_particles: int) -> float:
    """Particle-steps of the taps a pack's run directory already holds."""
    return _steps_of_segments(Path(out).glob("stages/*/seg*/" + RECORD), n_particles)


def done_in_cache(proto: Protocol, n_particles: int) -> float:
    """Particle-steps of the pack's leading stages the stage cache holds: a run fetches them
    instead of computing them (a knob's cell whose base cell ran its packs here)."""
    root = stagecache.cache_root()
    total = 0.0
    for i in range(len(proto.stages)):
        entry = stagecache.entry(root, proto.stage_hash(i))
        if entry is None:
            break
        total += _steps_of_segments(entry.glob("seg*/" + RECORD), n_particles)
    return total


def done_steps(out: Path, proto: Protocol) -> float:
    """What a pack need not compute again: its run directory's taps, or, before it started
    (or while it holds less), the leading stages the stage cache holds."""
    n = cp.n_particles(proto)
    return max(done_in_run_dir(out, n), done_in_cache(proto, n))


def is_complete(out: Path) -> bool:
    """Whether a run directory's summary says its run is complete."""
    try:
        return store.read_json(Path(out) / SUMMARY).get("status") == "complete"
    except (OSError, ValueError):
        return False


def speed_of_runs(runs_root: Path) -> float | None:
    """Particle-steps per second of one LIGGGHTS process over the tap segments under a runs
    root (run directories do not outlive their machine: every one there ran here)."""
    steps = seconds = 0.0
    for rec_path in Path(runs_root).glob("**/stages/*/seg*/" + RECORD):
        try:
            rec = store.read_json(rec_path)
            summary = store.read_json(rec_path.parents[3] / SUMMARY)
        except (OSError, ValueError):
            continue
        taps = [t for t in rec.get("taps", []) if t.get("index", 0) > 0]
        n = summary.get("n_particles")
        if not taps or not n or not rec.get("liggghts_s"):
            continue
        steps += n * sum(t.get("steps", 0) for t in taps)
        seconds += rec["liggghts_s"]
    return steps / seconds if seconds > 0 else None


def speed_here(records: Sequence[ledger.Record], runs_root: Path) -> tuple[float, str]:
    """Particle-steps per second of one LIGGGHTS process here, and where it comes from.

    The run directories under ``runs_root`` (this machine's own), else the records made on
    this machine, else the median of the ledger's records (other machines: a guess within
    the 4x they vary by), else :data:`NOMINAL_SPEED`.
    """
    here = speed_of_runs(runs_root)
    if here:
        return here, "measured on this machine (its run directories)"
    me = provenance.machine().get("machine_id")
    mine = [r.data["cost"].get("speed") for r in records
            if (r.data.get("machine") or {}).get("machine_id") == me]
    mine = [s for s in mine if s]
    if mine:
        return statistics.median(mine), "measured on this machine (its records)"
    others = [s for r in records if (s := r.data["cost"].get("speed"))]
    if others:
        return statistics.median(others), (f"the median of {len(others)} records made on "
                                           "other machines (nothing measured here yet)")
    return NOMINAL_SPEED, "a nominal guess (nothing measured yet)"


def plan_factor(camp: cp.Campaign, records: Sequence[ledger.Record]) -> float:
    """How much the campaign's recorded packs cost over their plans (median over cells with
    records; 1 without any): the plan omits relaxations beyond the minimum and rests that run
    past their first quiet taps, by the same share in cells of one scene."""
    ratios = []
    for c in camp.cells:
        steps = [r.particle_steps for r in records if r.cell == c.name and r.particle_steps > 0]
        if steps:
            ratios.append(statistics.median(steps) /
                          cp.planned_particle_steps(camp.base_protocol(c)))
    return float(statistics.median(ratios)) if ratios else 1.0


def cell_estimate(cell: cp.Cell, records: Sequence[ledger.Record], decks: str,
                  plan: float, factor: float = 1.0) -> tuple[float, str]:
    """A pack's particle-steps: the median of the cell's records on these decks, else the
    median of all its records, else the plan times ``factor`` (:func:`plan_factor`)."""
    mine = [r.particle_steps for r in records if r.cell == cell.name and r.decks == decks]
    mine = mine or [r.particle_steps for r in records if r.cell == cell.name]
    mine = [s for s in mine if s > 0]
    if mine:
        return float(statistics.median(mine)), "records"
    return plan * factor, "plan"


def missing(camp: cp.Campaign, records: Sequence[ledger.Record], runs_root: Path,
            np_ranks: int = 1, cell: str | None = None, pack: int | None = None
            ) -> list[Task]:
    """The packs of ``camp`` without a record on today's decks, in the order they run.

    ``cell`` and ``pack`` pick one (a task of a job array); a pack outside ``1..packs`` is an
    :class:`InputError`. A pack picked this way is returned even if it has a record (it is
    then rerun and its record compared).
    """
    cells = [camp.cell(cell)] if cell is not None else camp.cells
    factor = plan_factor(camp, records)
    tasks = []
    for c in cells:
        base = camp.base_protocol(c)
        decks = ledger.decks_digest(base, np_ranks)
        mesh = ledger.mesh_digest(base)
        plan = cp.planned_particle_steps(base)
        est, how = cell_estimate(c, records, decks, plan, factor)
        have = {r.pack for r in records if r.cell == c.name and r.ran_on(decks, mesh)}
        packs = [pack] if pack is not None else range(1, c.packs + 1)
        for k in packs:
            proto = camp.protocol(c, k)
            if pack is None and k in have:
                continue
            out = cp.pack_dir(runs_root, camp, c.name, k)
            tasks.append(Task(camp, c, k, proto, out, decks, est, done_steps(out, proto), how,
                              finished=is_complete(out)))
    return sorted(tasks, key=lambda t: t.order)


@dataclass
class Outcome:
    """How one task ended: its summary, what ``on_done`` returned, or the error."""

    task: Task
    summary: dict[str, Any] | None = None
    result: Any = None
    error: TaplabError | None = None


@dataclass
class Schedule:
    """What a campaign run did and left (for the command's report)."""

    outcomes: list[Outcome] = field(default_factory=list)
    skipped: list[tuple[Task, str]] = field(default_factory=list)


def run(tasks: Sequence[Task], budget_s: float, jobs: int, np_ranks: int,
        speed: Callable[[], float], on_done: Callable[[Task, Path], Any],
        overrun: bool = False, say: Callable[[str], None] = print,
        binary: str | None = None) -> Schedule:
    """Run ``tasks`` in their order, ``jobs`` at a time, within ``budget_s`` seconds.

    Parameters
    ----------
    tasks
        As :func:`missing` orders them.
    budget_s
        Wall-clock seconds from now; a task starts only if its estimate fits what is left
        (with ``overrun``: whatever its estimate).
    jobs, np_ranks
        LIGGGHTS processes at a time, and ranks each.
    speed
        Particle-steps per second of one process, asked before each start (it is measured
        afresh as segments finish).
    on_done
        Called with each task whose run completed, and its run directory; what it returns is
        kept in the outcome. Its errors are the outcome's error.

    Tasks that share their preparation do not run side by side while it is being computed:
    the second would wait for the first's stages anyway (the stage cache) and hold a core
    idle. Once the cache holds it (or the cache is off, so that nothing is waited for), they
    do.
    """
    t0 = time.monotonic()
    cache = stagecache.cache_root()

    def shared_ready(task: Task) -> bool:
        return cache is None or stagecache.has(cache, task.proto.stage_hash(0))

    pending = list(tasks)
    out = Schedule()

    def one(task: Task) -> Outcome:
        opts = RunOptions(np=np_ranks, binary=binary, progress=False,
                          on_note=lambda text: say(f"{task.name}: {text}"))
        try:
            summary = Runner(task.proto, task.out, opts).run()
            if summary.get("status") != "complete":
                return Outcome(task, summary)
            say(f"{task.name}: run complete; analysing")
            return Outcome(task, summary, on_done(task, task.out))
        except TaplabError as exc:
            return Outcome(task, error=exc)
        except Exception as exc:
            # a bug in one pack's analysis: named, its run directory kept, the other packs go
            # on (exit 1: not the user's input)
            return Outcome(task, error=TaplabError(
                f"{task.name}: {type(exc).__name__}: {exc} (its run directory {task.out} is "
                "kept; `taplab analyze` and `taplab fit` on it show where)"))

    running: dict[Future, Task] = {}
    with ThreadPoolExecutor(max_workers=max(1, jobs)) as pool:
        while pending or running:
            started = False
            while pending and len(running) < jobs:
                left = budget_s - (time.monotonic() - t0)
                pick = next_task(pending, list(running.values()), left, speed(), overrun,
                                 shared_ready)
                if pick is None:
                    break
                pending.remove(pick)
                say(f"{pick.name}: starting ({pick.left_steps:.3g} particle-steps left, "
                    f"~{hours(pick.left_steps / speed())} here)")
                running[pool.submit(one, pick)] = pick
                started = True
            if not running:
                break
            if not started or len(running) >= jobs or not pending:
                finished, _ = wait(list(running), return_when=FIRST_COMPLETED)
                for f in finished:
                    running.pop(f)
                    out.outcomes.append(f.result())
    left = budget_s - (time.monotonic() - t0)
    for t in pending:
        out.skipped.append((t, f"estimated {hours(t.left_steps / speed())} here, "
                               f"{hours(max(left, 0))} of the budget left"))
    return out


def next_task(pending: Sequence[Task], running: Sequence[Task], left_s: float, speed: float,
              overrun: bool, shared_ready: Callable[[Task], bool]) -> Task | None:
    """The first of ``pending`` to start now, or None.

    A task is passed over while a running one shares its preparation and that is not yet in
    the stage cache (``shared_ready``), and when its estimate at ``speed`` particle-steps/s
    exceeds the ``left_s`` seconds of the budget (unless ``overrun``).
    """
    busy = {t.proto.stage_hash(0) for t in running}
    for t in pending:
        if t.proto.stage_hash(0) in busy and not shared_ready(t):
            continue
        if overrun or t.left_steps / speed <= left_s:
            return t
    return None


def hours(seconds: float) -> str:
    """A duration as text (s, min or h)."""
    if seconds < 90:
        return f"{seconds:.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def status(camp: cp.Campaign, records: Sequence[ledger.Record], runs_root: Path,
           np_ranks: int = 1, machine_records: Sequence[ledger.Record] | None = None
           ) -> dict[str, Any]:
    """Each cell's packs wanted, done and passing, its particle-steps done and left, and the
    time left here; and every record. The keys of ``taplab campaign status --json``.

    A pack is done when it has a record on the decks today's code renders for its cell; the
    records on other decks are counted apart (``packs_on_other_decks``): the cell's statistics
    do not pool them with today's. ``machine_records`` (default ``records``) are those the
    speed here is read from: a machine's speed is every campaign's.
    """
    speed, speed_from = speed_here(records if machine_records is None else machine_records,
                                   runs_root)
    factor = plan_factor(camp, records)
    cells = []
    for c in camp.cells:
        base = camp.base_protocol(c)
        decks = ledger.decks_digest(base, np_ranks)
        mesh = ledger.mesh_digest(base)
        mine = [r for r in records if r.cell == c.name and not r.duplicate]
        today = [r for r in mine if r.ran_on(decks, mesh)]
        done_packs = sorted({r.pack for r in today})
        est, how = cell_estimate(c, records, decks, cp.planned_particle_steps(base), factor)
        left_packs = [k for k in range(1, c.packs + 1) if k not in done_packs]
        under_way = [k for k in left_packs
                     if (cp.pack_dir(runs_root, camp, c.name, k) / SUMMARY).is_file()]
        left = sum(max(0.0, est - done_steps(cp.pack_dir(runs_root, camp, c.name, k),
                                             camp.protocol(c, k)))
                   for k in left_packs)
        cells.append({
            "name": c.name, "priority": c.priority, "base": c.base,
            "packs_wanted": c.packs, "packs_done": len(done_packs),
            "packs_passing": sum(1 for r in today if r.controls_passed is True),
            "packs_on_other_decks": len({r.pack for r in mine if not r.ran_on(decks, mesh)}),
            "duplicates": sum(1 for r in records if r.cell == c.name and r.duplicate),
            "n_particles": cp.n_particles(base), "gentle_taps": cp.gentle_taps(base),
            "particle_steps_done": sum(r.particle_steps for r in today),
            "particle_steps_left": left, "particle_steps_per_pack": est,
            "estimate_from": how, "time_left_s": left / speed,
            "packs_under_way": under_way,
            "decks_sha256": decks})
    return {"campaign": camp.name, "speed_particle_steps_per_s": speed,
            "speed_from": speed_from, "cells": cells,
            "records": [{"cell": r.cell, "pack": r.pack, "seed": r.data["seed"],
                         # the code that ran the pack (its last segment's), else the one
                         # that filed it (records made before segments kept theirs)
                         "commit": ((r.data.get("commits_ran") or [None])[-1]
                                    or r.data.get("commit") or {}).get("id"),
                         "n_particles": r.data["n_particles"],
                         "gentle_taps": r.data["gentle_taps"],
                         "controls_passed": r.controls_passed,
                         "decks_sha256": r.decks, "duplicate": r.duplicate,
                         "file": str(r.path)} for r in records]}
