"""``taplab run PROTOCOL``: run (or resume) a tapping protocol with LIGGGHTS."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from taplab.workflow.errors import InputError
from taplab.workflow.runner import RunOptions, run_file


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "run", help="run a tapping protocol with LIGGGHTS (resumes an interrupted run)",
        description="Run every stage of PROTOCOL in OUT. A finished stage or segment is never "
        "recomputed; an interrupted run resumes from its last restart file. OUT defaults to "
        "runs/NAME-HASH, keyed by the hash of the protocol's parameters. With --replicas N, "
        "N independent packs (preparation seeds derived from the protocol's) run into "
        "OUT/replica=1 ... OUT/replica=N, --jobs at a time; the members of a sweep run the "
        "same way, and a stage they share is computed once.")
    p.add_argument("protocol", help="protocol file (.toml) or the name of a shipped protocol "
                   "(see 'taplab protocols')")
    p.add_argument("--out", type=Path, default=None, help="run directory (default: "
                   "runs/NAME-HASH)")
    p.add_argument("--np", type=int, default=1, help="MPI ranks for each LIGGGHTS process "
                   "(mpirun -np N); default 1")
    p.add_argument("--replicas", type=int, default=1, help="independent packs of the protocol "
                   "(default 1: one run, no replica directories)")
    p.add_argument("--jobs", type=int, default=None, help="members (replicas, sweep values) run "
                   "at a time (default: as many as the cores hold at --np ranks each)")
    p.add_argument("--force-jobs", action="store_true", help="allow --jobs x --np above the "
                   "number of cores")
    p.add_argument("--replica", type=int, default=None, metavar="K",
                   help="run only replica K of the set (one task of a cluster job array)")
    p.add_argument("--member", default=None, metavar="LABEL",
                   help="run only the sweep member LABEL (e.g. taps=20), into the sweep's "
                   "directory (one task of a job array over a sweep)")
    p.add_argument("--liggghts", default=None, help="LIGGGHTS binary (default: $TAPLAB_LIGGGHTS "
                   "or 'liggghts' on PATH)")
    p.add_argument("--keep-dumps", action="store_true", help="keep the raw LIGGGHTS text dumps "
                   "after they are parsed into run.h5")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run ``taplab run``; prints one JSON line per run directory."""
    # argparse hands '--np=--' through as [] without calling type=int
    for name in ("np", "replicas"):
        value = getattr(args, name)
        if not isinstance(value, int) or value < 1:
            raise InputError(f"--{name}", value, "an integer >= 1")
    opts = RunOptions(np=args.np, binary=args.liggghts, keep_dumps=args.keep_dumps,
                      progress=not args.quiet)
    done = run_file(args.protocol, args.out, opts, replicas=args.replicas, jobs=args.jobs,
                    only=args.replica, force_jobs=args.force_jobs, member=args.member)
    for target, summary in done:
        last = summary["taps"][-1] if summary["taps"] else {}
        print(json.dumps({"out": str(target), "status": summary["status"],
                          "n_particles": summary["n_particles"], "taps": len(summary["taps"]),
                          "phi_surface_end": last.get("phi_surface"),
                          "wall_time_s": round(summary["wall_time_s"], 2)}), file=sys.stdout)
    return 0
