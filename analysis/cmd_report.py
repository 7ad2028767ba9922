"""``taplab report RUN``: one self-contained HTML page of a run.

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
        "report", help="write one self-contained HTML page of a run",
        description=(
            "Write one HTML page holding the protocol and scene parameters (params.json), the "
            "summary numbers (summary.json), every figure under RUN/figures/ embedded as PNG, "
            "and rendered scenes of the last kept state (rendered first when missing)."),
    )
    p.add_argument("run", type=Path, metavar="RUN", help="run directory, or a replica set "
                   "(taplab run --replicas N): its pack-to-pack numbers and figures, from "
                   "SET/fit.json")
    p.add_argument("--out", type=Path, default=None,
                   help="HTML file to write (default: RUN/report.html)")
    p.add_argument("--no-scenes", action="store_true",
                   help="do not render missing scenes (embed only the figures that exist)")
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
                              size=(args.scene_size, args.scene_size))
    print(f"wrote {out}")
    return 0
