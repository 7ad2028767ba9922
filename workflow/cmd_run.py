"""``taplab run PROTOCOL``: run (or resume) a tapping protocol with LIGGGHTS."""

from __future__ import annotations

import argparse
from pathlib import Path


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


def default_out(name: str, hashes: list[str]) -> Path:
    from taplab.workflow.protocol import digest

    key = hashes[0] if len(hashes) == 1 else digest(hashes)
    return Path("runs") / f"{name}-{key[:8]}"


def main(args: argparse.Namespace) -> int:
    import json
    import sys

    from taplab.workflow import protocol
    from taplab.workflow.errors import InputError
    from taplab.workflow.runner import Runner, RunOptions

    # argparse hands '--np=--' through as [] without calling type=int
    if not isinstance(args.np, int) or args.np < 1:
        raise InputError("--np", args.np, "an integer >= 1")
    found = protocol.read_variants(args.protocol)
    base_name = found[0][1].name.split("[")[0]
    out = args.out or default_out(base_name, [p.run_hash() for _, p in found])
    opts = RunOptions(np=args.np, binary=args.liggghts, keep_dumps=args.keep_dumps,
                      progress=not args.quiet)
    for label, proto in found:
        target = out / label if label else out
        summary = Runner(proto, target, opts).run()
        last = summary["taps"][-1] if summary["taps"] else {}
        print(json.dumps({"out": str(target), "status": summary["status"],
                          "n_particles": summary["n_particles"], "taps": len(summary["taps"]),
                          "phi_surface_end": last.get("phi_surface"),
                          "wall_time_s": round(summary["wall_time_s"], 2)}), file=sys.stdout)
    return 0
