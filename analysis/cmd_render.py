"""``taplab render RUN``: off-screen pictures, movies and VTK files of the kept rest states.

The work is :func:`taplab.analysis.pipeline.render.render_run`; this module parses the options
and prints.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from taplab.analysis import scenes as sc
from taplab.analysis.pipeline.render import RenderOptions, render_run


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 800x800, got {text!r}") from None
    return w, h


def register(subparsers: Any) -> None:
    """Add ``taplab render`` to the command line."""
    p = subparsers.add_parser(
        "render", help="render kept rest states off-screen (PNG, GIF/MP4 movie, VTK files)",
        description=(
            "Render a kept rest state of a run off-screen (no display needed): beads coloured "
            "by a field, the force network as tubes whose width follows |f_n|, the contacts "
            "that slid in that tap, or displacement arrows since the previous kept state. "
            "Colour scales are fixed over the whole run so that frames compare."),
    )
    p.add_argument("run", type=Path, metavar="RUN", help="run directory (holds run.h5)")
    p.add_argument("--tap", type=int, default=None,
                   help="kept state to render (tap number; default: the last kept state)")
    p.add_argument("--scene", choices=sc.SCENES, default="pile",
                   help="pile: beads coloured by --field; forces: force-network tubes; "
                        "sliding: contacts that slid or formed in that tap (from "
                        "`taplab analyze`, else detected here against the previous kept "
                        "state); "
                        "displacement: arrows since the previous kept state (default: pile)")
    p.add_argument("--field", choices=tuple(sc.BEAD_FIELDS), default="coordination",
                   help="bead colour of the pile scene (default: coordination)")
    p.add_argument("--out", type=Path, default=None,
                   help="PNG file to write (default: RUN/figures/scenes/<scene>_<tap>.png)")
    p.add_argument("--movie", type=Path, default=None, metavar="FILE.gif",
                   help="write a movie over --taps instead of one PNG (.gif with Pillow; "
                        ".mp4 needs ffmpeg on the PATH)")
    p.add_argument("--taps", default=None, metavar="A:B[:K]",
                   help="kept states of the movie or of the VTK export, inclusive, every "
                        "K-th, or 'all' (movie default: all; VTK default: --tap)")
    p.add_argument("--fps", type=float, default=5.0, help="movie frames per second (default 5)")
    p.add_argument("--vtk", type=Path, default=None, metavar="DIR",
                   help="also write .vtu beads, .vtp contacts (pairs and wall contacts), the "
                        "cell walls and .pvd time series that ParaView opens into DIR, for "
                        "--taps (default: --tap)")
    p.add_argument("--vtk-only", action="store_true",
                   help="with --vtk: write the VTK files only, render nothing (no OpenGL "
                        "needed)")
    p.add_argument("--clip", default="y", choices=("x", "y", "z", "none"),
                   help="axis of the clip plane that opens the pack (default: y, the thin "
                        "direction of the cell); none to show everything")
    p.add_argument("--clip-at", type=float, default=0.5, metavar="FRACTION",
                   help="position of the clip plane as a fraction of the cell along its axis "
                        "(default 0.5)")
    p.add_argument("--keep", choices=("above", "below"), default="above",
                   help="side of the clip plane kept (default: above, away from the camera)")
    p.add_argument("--min-force", type=float, default=1.0, metavar="FACTOR",
                   help="forces scene: draw contacts with |f_n| >= FACTOR x the run's mean "
                        "|f_n| (default 1: the strong network); 0 draws all")
    p.add_argument("--since", type=int, default=None, metavar="TAP",
                   help="displacement reference state (default: the previous kept state)")
    p.add_argument("--lab-frame", action="store_true",
                   help="keep the affine part of the displacement (default: removed, since "
                        "only relative motion rearranges contacts)")
    p.add_argument("--scale", choices=("run", "stage", "shown"), default="run",
                   help="colour scale over all kept states of the run (default), over those "
                        "of the shown state's stage (gentle taps move beads by nm, compaction "
                        "taps by um: 'stage' resolves the former), or over the rendered taps "
                        "only; run and stage scales are cached")
    p.add_argument("--beads", choices=("auto", "glyph", "imposter"), default="auto",
                   help="sphere drawing: glyph meshes, shaded point imposters, or auto "
                        f"(glyphs up to {sc.GLYPH_LIMIT} beads)")
    p.add_argument("--size", type=_size, default=(800, 800), metavar="WxH",
                   help="image size in pixels (default 800x800)")
    p.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    """Carry out ``taplab render``; returns the exit code."""
    opts = RenderOptions(scene=args.scene, field=args.field,
                         clip_axis=None if args.clip == "none" else args.clip,
                         clip_at=args.clip_at, clip_keep=args.keep, bead_style=args.beads,
                         min_force=args.min_force, since=args.since, lab_frame=args.lab_frame,
                         scale_over=args.scale, size=tuple(args.size))
    done = render_run(args.run, opts, tap=args.tap, out=args.out, movie=args.movie,
                      taps=args.taps, fps=args.fps, vtk=args.vtk, vtk_only=args.vtk_only)
    if "movie" in done:
        print(f"wrote {done['movie']} ({done['frames']} frames, taps up to {done['last_tap']})")
    if "png" in done:
        drawn = ", ".join(f"{k} {int(v)}" for k, v in done["drawn"].items())
        print(f"wrote {done['png']} ({drawn})")
    if "vtk" in done:
        print(f"wrote {len(done['vtk'])} VTK files into {args.vtk}")
    return 0
