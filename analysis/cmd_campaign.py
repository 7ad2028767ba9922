"""``taplab campaign status|run|report NAME``: results that accumulate pack by pack.

The work is :func:`taplab.workflow.campaign_schedule.status`,
:func:`taplab.analysis.pipeline.campaign_runs.run_campaigns` and
:func:`taplab.analysis.pipeline.campaign_report.write_report`; this module parses the options
and prints.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from taplab.analysis import dws
from taplab.analysis.pipeline import campaign_report
from taplab.analysis.pipeline.campaign_packs import check_probe_options
from taplab.analysis.pipeline.campaign_runs import run_campaigns
from taplab.workflow import campaign as cp
from taplab.workflow import campaign_schedule as cr
from taplab.workflow import ledger, replicas, store
from taplab.workflow.errors import InputError

HELP = "campaigns of packs that accumulate in a committed ledger (status, run, report)"


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--ledger", type=Path, default=None, help="the ledger directory (default: "
                   "$TAPLAB_LEDGER, else ./ledger)")
    p.add_argument("--runs", type=Path, default=None, help="root of the packs' run "
                   "directories, RUNS/CAMPAIGN/CELL/replica=K (default: $TAPLAB_RUNS, else "
                   "./runs)")
    p.add_argument("--np", type=int, default=1, help="MPI ranks of each LIGGGHTS process "
                   "(the decks, hence the records, depend on it; default 1)")


def register(subparsers: Any) -> None:
    """Add ``taplab campaign`` and its subcommands."""
    p = subparsers.add_parser(
        "campaign", help=HELP, description=(
            "A campaign file (inputs/campaigns/NAME.toml, or a path) names cells: a protocol, "
            "a sweep member, overrides and the packs wanted. Each finished pack leaves a "
            "record in the ledger (a directory committed with the code), so that results "
            "accumulate across sessions and machines. Shipped campaigns: "
            + ", ".join(sorted(cp.shipped())) + "."))
    sub = p.add_subparsers(dest="campaign_command", metavar="SUBCOMMAND")

    s = sub.add_parser("status", help="packs wanted, done and passing per cell; cost left")
    s.add_argument("name", metavar="NAME", help="campaign name or file")
    s.add_argument("--json", action="store_true", help="print the status as JSON")
    _common(s)
    s.set_defaults(func=status_command)

    r = sub.add_parser("run", help="run the highest-priority missing packs within a budget",
                       description="Run the missing packs of the campaigns named, highest "
                       "priority first, side by side as the cores allow; each finished pack "
                       "is analysed, fitted and recorded in the ledger at once. A pack whose "
                       "estimated time does not fit what is left of the budget is not "
                       "started (unless --overrun). Killed, it resumes from its run "
                       "directory next time.")
    r.add_argument("names", nargs="+", metavar="NAME", help="campaign names or files")
    r.add_argument("--budget", required=True, help="wall-clock time to use: 90m, 8h, 1h30m")
    r.add_argument("--jobs", type=int, default=None, help="LIGGGHTS processes at a time "
                   "(default: the cores over --np)")
    r.add_argument("--cell", default=None, help="only this cell")
    r.add_argument("--pack", type=int, default=None, help="only pack K of --cell (one task "
                   "of a job array; it runs even if recorded, and the records are compared)")
    r.add_argument("--overrun", action="store_true", help="start packs whose estimate "
                   "exceeds what is left of the budget")
    r.add_argument("--liggghts", default=None, help="LIGGGHTS binary")
    _common(r)
    r.set_defaults(func=run_command)

    rep = sub.add_parser("report", help="tables, figures and an HTML page from the ledger")
    rep.add_argument("name", metavar="NAME", help="campaign name or file")
    rep.add_argument("--out", type=Path, default=None, help="directory of the report "
                     "(default: campaign-NAME/)")
    rep.add_argument("--json", action="store_true", help="print the report's numbers as JSON")
    rep.add_argument("--probe-height", type=float, default=None, help="compute every pack's "
                     "speckle again from its record's rest states with this probe slab "
                     "(height of its centre over the pile's; the shipped probe: 1/3)")
    rep.add_argument("--probe-thickness", type=float, default=None,
                     help="... its thickness in bead diameters (shipped: 6)")
    rep.add_argument("--wall-margin", type=float, default=None,
                     help="... its distance from side walls in bead diameters (shipped: 2)")
    rep.add_argument("--L-over-lstar", dest="L_over_lstar", type=float, default=None,
                     help="compute the speckle again with this cell thickness over l* "
                     "(shipped: the records')")
    _common(rep)
    rep.set_defaults(func=report_command)
    p.set_defaults(func=lambda _args: _help(p))


def _help(p: argparse.ArgumentParser) -> int:
    p.print_help()
    return 2


def _ranks(args: argparse.Namespace) -> None:
    if not isinstance(args.np, int) or args.np < 1:
        raise InputError("--np", args.np, "an integer >= 1")


def status_command(args: argparse.Namespace) -> int:
    """``taplab campaign status NAME``."""
    _ranks(args)
    camp = cp.read(args.name)
    root = ledger.root_dir(args.ledger)
    runs = cp.runs_root(args.runs)
    st = cr.status(camp, ledger.read_records(root, camp.name), runs, args.np,
                   ledger.read_all(root))
    if args.json:
        print(json.dumps(store.jsonable(st), indent=1))
        return 0
    print(f"campaign {camp.name} (ledger {root / camp.name}); one LIGGGHTS process here: "
          f"{st['speed_particle_steps_per_s']:.3g} particle-steps/s ({st['speed_from']})")
    head = ("cell", "prio", "packs", "done", "passing", "beads", "gentle",
            "p-steps done", "p-steps left", "time left")
    rows = [(c["name"], c["priority"], c["packs_wanted"], c["packs_done"], c["packs_passing"],
             c["n_particles"], c["gentle_taps"], f"{c['particle_steps_done']:.3g}",
             f"{c['particle_steps_left']:.3g}" + ("" if c["estimate_from"] == "records"
                                                  else " (plan)"),
             cr.hours(c["time_left_s"])) for c in st["cells"]]
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows, strict=True)]
    for row in (head, *rows):
        print("  ".join(str(x).ljust(w) for x, w in zip(row, widths, strict=True)))
    for c in st["cells"]:
        if c["packs_under_way"]:
            print(f"  {c['name']}: pack(s) {', '.join(map(str, c['packs_under_way']))} under way "
                  f"in {runs} (a run resumes there; gone with the machine, it is rerun)")
        if c["packs_on_other_decks"]:
            print(f"  {c['name']}: {c['packs_on_other_decks']} pack(s) recorded on other decks "
                  "(older code): kept apart, rerun on today's")
        if c["duplicates"]:
            print(f"  {c['name']}: {c['duplicates']} second record(s) of a pack that differ "
                  "from the first (see taplab campaign report)")
    left = sum(c["time_left_s"] for c in st["cells"])
    print(f"left: {sum(c['particle_steps_left'] for c in st['cells']):.3g} particle-steps, "
          f"{cr.hours(left)} on one process ({cr.hours(left / max(1, replicas.usable_cores()))} on "
          f"{replicas.usable_cores()} cores)")
    return 0


def run_command(args: argparse.Namespace) -> int:
    """``taplab campaign run NAME... --budget D``."""
    _ranks(args)
    budget = cr.parse_duration(args.budget)
    sched = run_campaigns(args.names, budget, ledger.root_dir(args.ledger),
                          cp.runs_root(args.runs), args.np, args.jobs, args.cell, args.pack,
                          args.overrun,
                          say=lambda line: print(line, flush=True), binary=args.liggghts)
    failed = [o for o in sched.outcomes if o.error is not None]
    for o in sched.outcomes:
        if o.error is None and o.result is None:
            print(f"{o.task.name}: not finished ({(o.summary or {}).get('status')}); "
                  "resume with the same command")
    for t, why in sched.skipped:
        print(f"{t.name}: not started: {why}")
    done = [o for o in sched.outcomes if o.result is not None]
    print(f"{len(done)} pack(s) recorded, {len(failed)} failed, {len(sched.skipped)} left")
    for o in failed:
        print(f"taplab campaign run: error: {o.task.name}: {o.error}", file=sys.stderr)
    return max((o.error.exit_code for o in failed), default=0)


def report_command(args: argparse.Namespace) -> int:
    """``taplab campaign report NAME``."""
    _ranks(args)
    probe = optics = None
    if any(v is not None for v in (args.probe_height, args.probe_thickness, args.wall_margin)):
        default = dws.ProbeVolume()
        probe = check_probe_options(
            default.relative_height if args.probe_height is None else args.probe_height,
            default.thickness_d if args.probe_thickness is None else args.probe_thickness,
            default.wall_margin_d if args.wall_margin is None else args.wall_margin)
    if args.L_over_lstar is not None:
        optics = dws.Optics(L_over_lstar=args.L_over_lstar)
    out = campaign_report.write_report(args.name, ledger.root_dir(args.ledger), args.out,
                                       args.np, probe, optics)
    if args.json:
        print(json.dumps(store.jsonable(out["json"]), indent=1))
    else:
        for line in out["lines"]:
            print(line)
        print(f"wrote {out['html']}")
    return 0
