"""``taplab analyze RUN``: contact statistics, yield events and the model's inputs of a run.

The work is :func:`taplab.analysis.pipeline.analyze.analyze_run` (what it writes is described
there), :func:`~taplab.analysis.pipeline.analyze.analyze_sweep` and, for replica sets,
:mod:`taplab.analysis.pipeline.analyze_replicas`; this module parses the options and prints.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from taplab.analysis.pipeline.analyze import (
    AnalyzeOptions,
    analyze_run,
    analyze_sweep,
    describe,
)
from taplab.analysis.pipeline.analyze_replicas import analyze_replica_set, analyze_replica_sweep
from taplab.workflow import replicas, sweeps

HELP = "contact statistics, yield fractions and omega_y / P_rej of a run into run.h5"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``analyze`` subcommand."""
    p = subparsers.add_parser(
        "analyze", help=HELP,
        description=(
            "Analyse the kept rest states of a run directory: force distributions, "
            "mobilisation and trap depths, coordination, contacts at the Coulomb limit; "
            "between consecutive states, the contacts lost, created and slid by each tap "
            "((lost + slid) over the contacts before it is the yield fraction F, written as "
            "sliding_fraction in summary.json, with the fractions by absolute slip "
            "sliding_fraction_by_slip_m and the null-tap control); per tap amplitude the "
            "measured omega_y(depth) "
            "and the distribution of renewed contacts P_rej. Results go to run.h5 under "
            "/analysis and figures to RUN/figures."))
    p.add_argument("run", metavar="RUN", help="run directory (holds params.json and run.h5), "
                   "or a sweep's directory: every run directory in it is analysed, or a replica "
                   "set (taplab run --replicas N): every replica is analysed")
    p.add_argument("--slip-tolerance", type=float, default=None,
                   help="slip above which a contact slid, in units of its spring length at the "
                        "Coulomb limit mu F_n / k_t (default 1e-2)")
    p.add_argument("--coulomb-tolerance", type=float, default=None,
                   help="a contact is at the Coulomb limit when k_t |history| / (mu F_n) >= 1 - "
                        "this (default 1e-3)")
    p.add_argument("--depth-bins", type=int, default=12,
                   help="number of trap-depth bins (equal counts) for omega_y (default 12)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--ignore-lock", action="store_true",
                   help="analyse even if RUN/lock says another process works on the run")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Entry point of ``taplab analyze`` (one run, or every member of a sweep directory)."""
    opts = AnalyzeOptions(slip_tolerance=args.slip_tolerance,
                          coulomb_tolerance=args.coulomb_tolerance, depth_bins=args.depth_bins,
                          figures=not args.no_figures, ignore_lock=args.ignore_lock)
    root = Path(args.run)
    if replicas.is_set(root):
        analyze_replica_set(root, opts, progress=print)
        return 0
    if sweeps.replica_sets(root):
        analyze_replica_sweep(root, opts, progress=print)
        return 0
    if sweeps.members(root):
        analyze_sweep(root, opts, progress=print)
        return 0
    for line in describe(analyze_run(root, opts), root):
        print(line)
    return 0
