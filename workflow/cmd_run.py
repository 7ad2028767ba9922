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
        "runs/NAME-HASH, keyed by the hash of the protocol's parameters.")
    p.add_argument("protocol", help="protocol file (.toml) or the name of a shipped protocol "
                   "(see 'taplab protocols')")
    p.add_argument("--out", type=Path, default=None, help="run directory (default: "
                   "runs/NAME-HASH)")
    p.add_argument("--np", type=int, default=1, help="MPI ranks for LIGGGHTS (mpirun -np N); "
                   "default 1")
    p.add_argument("--liggghts", default=None, help="LIGGGHTS binary (default: $TAPLAB_LIGGGHTS "
                   "or 'liggghts' on PATH)")
    p.add_argument("--keep-dumps", action="store_true", help="keep the raw LIGGGHTS text dumps "
                   "after they are parsed into run.h5")
    p.add_argument("--quiet", action="store_true", help="no progress display")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run ``taplab run``; prints one JSON line per run directory."""
    # argparse hands '--np=--' through as [] without calling type=int
    if not isinstance(args.np, int) or args.np < 1:
        raise InputError("--np", args.np, "an integer >= 1")
    opts = RunOptions(np=args.np, binary=args.liggghts, keep_dumps=args.keep_dumps,
                      progress=not args.quiet)

    def done(target: Path, summary: dict) -> None:
        last = summary["taps"][-1] if summary["taps"] else {}
        print(json.dumps({"out": str(target), "status": summary["status"],
                          "n_particles": summary["n_particles"], "taps": len(summary["taps"]),
                          "phi_surface_end": last.get("phi_surface"),
                          "wall_time_s": round(summary["wall_time_s"], 2)}), file=sys.stdout)

    run_file(args.protocol, args.out, opts, on_done=done)
    return 0
