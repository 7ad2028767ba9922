"""``taplab report RUN``: one self-contained HTML page of a run, a sweep or a replica set.

The work is :func:`taplab.analysis.pipeline.report.write_report` (of a replica set:
:mod:`taplab.analysis.pipeline.report_replicas`); this module parses the options and prints.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from taplab.analysis.pipeline.report import write_report
from taplab.workflow.errors import InputError


def register(subparsers: Any) -> None:
    """Add ``taplab report`` to the command line."""
    p = subparsers.add_parser(
        "report", help="write one self-contained HTML page of a run, sweep or replica set",
        description=(
            "Write one HTML page that leads with the result: this run's headline numbers "
            "(F, alpha, beta, tau, the trap model's x, phi_s) beside the paper's and the trap "
            "model's, then the paper's figures for this run, the rendered scenes of the last "
            "kept state with contacts (rendered first when missing), and the parameters and "
            "summaries folded away. Every figure is embedded as PNG. Given a sweep or replica "
            "directory (KEY=VALUE members), the page shows its fit's rows and figures and "
            "links to a page per member, written too."),
    )
    p.add_argument("run", type=Path, metavar="RUN",
                   help="run directory, a sweep (KEY=VALUE member runs) or a replica set "
                   "(taplab run --replicas N: its pack-to-pack numbers, from SET/fit.json)")
    p.add_argument("--out", type=Path, default=None,
                   help="HTML file to write (default: RUN/report.html)")
    p.add_argument("--no-scenes", action="store_true",
                   help="do not render missing scenes (embed only the figures that exist)")
    p.add_argument("--no-members", action="store_true",
                   help="for a sweep or replica directory: write its page only, not the "
                        "members' pages")
    p.add_argument("--scene-size", type=int, default=800, metavar="PIXELS",
                   help="width and height of rendered scenes in pixels (default 800)")
    p.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    """Carry out ``taplab report``; returns the exit code."""
    if not args.run.is_dir():
        raise InputError("RUN", str(args.run), "an existing run directory")
    if not 16 <= args.scene_size <= 8192:
        raise InputError("--scene-size", args.scene_size, "16 <= pixels <= 8192")
    out = write_report(args.run, args.out, scenes=not args.no_scenes,
                       size=(args.scene_size, args.scene_size), members=not args.no_members)
    print(f"wrote {out}")
    return 0
