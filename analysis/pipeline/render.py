"""Rendering a run: off-screen pictures, movies and VTK files of its kept rest states.

The glue between a run directory (:class:`~taplab.analysis.pipeline.runview.RunView`) and the
scenes of :mod:`taplab.analysis.scenes`: :func:`prepare` reads what a scene needs of one
state and fixes its colour scale over the run; :func:`render_tap`, :func:`render_movie` and
:func:`export_vtk` write PNG, GIF/MP4 or VTK files.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from taplab.analysis import scene_render
from taplab.analysis import scenes as sc
from taplab.analysis import vtk_export as vx
from taplab.analysis.pipeline.runview import (
    RunView,
    colour_ranges,
    contact_segments,
    displacement,
    pair_index,
    previous,
    span,
)
from taplab.workflow.errors import ConfigError, DataError, InputError


@dataclass
class RenderOptions:
    """What to draw, independent of the tap; mirrors the command-line options."""

    scene: str = "pile"
    field: str = "coordination"
    clip_axis: str | None = "y"
    clip_at: float = 0.5
    clip_keep: str = "above"
    bead_style: str = "auto"
    min_force: float = 1.0
    since: int | None = None
    lab_frame: bool = False
    scale_over: str = "run"
    size: tuple[int, int] = (800, 800)

    def validate(self) -> None:
        if self.scene not in sc.SCENES:
            raise InputError("--scene", self.scene, f"one of {', '.join(sc.SCENES)}")
        if self.field not in sc.BEAD_FIELDS:
            raise InputError("--field", self.field, f"one of {', '.join(sc.BEAD_FIELDS)}")
        if self.clip_axis not in (None, "x", "y", "z"):
            raise InputError("--clip", self.clip_axis, "one of x, y, z, none")
        if not 0.0 <= self.clip_at <= 1.0:
            raise InputError("--clip-at", self.clip_at, "a fraction of the cell in [0, 1]")
        if self.min_force < 0:
            raise InputError("--min-force", self.min_force, ">= 0 (a multiple of mean |f_n|)")
        if self.scale_over not in ("run", "stage", "shown"):
            raise InputError("--scale", self.scale_over, "one of run, stage, shown")
        if min(self.size) < 16 or max(self.size) > 8192:
            raise InputError("--size", "x".join(map(str, self.size)),
                             "WIDTHxHEIGHT with 16 <= each <= 8192 pixels")


def prepare(run: RunView, tap: int, opts: RenderOptions,
            shown: Sequence[int] | None = None) -> tuple[sc.Frame, sc.SceneSpec]:
    """Read what scene ``opts.scene`` needs of state ``tap`` and fix its spec.

    Parameters
    ----------
    run
        The run.
    tap
        A kept state.
    opts
        Scene options.
    shown
        All the taps of a movie, for ``--scale shown``.
    """
    opts.validate()
    run.check_tap(tap)
    box = run.box()
    clip = None
    if opts.clip_axis is not None:
        a = "xyz".index(opts.clip_axis)
        clip = sc.Clip(opts.clip_axis, box.lo[a] + opts.clip_at * (box.hi[a] - box.lo[a]),
                       opts.clip_keep)
    over = None if opts.scale_over in ("run", "stage") else list(shown or [tap])
    stage = run.stage_of(tap) if opts.scale_over == "stage" else None
    pos = run.read(tap, "particles", "position")
    rad = run.read(tap, "particles", "radius")
    frame = sc.Frame(pos, rad)
    spec = sc.SceneSpec(opts.scene, box, clip=clip, bead_style=opts.bead_style)
    frame.title = f"{opts.scene}, state after tap {run.state_tap(tap)}"

    if opts.scene == "pile":
        fld = opts.field
        label, units = sc.BEAD_FIELDS[fld]
        if fld == "coordination":
            ids = run.read(tap, "particles", "id")
            ii, jj = pair_index(ids, run.read(tap, "pairs", "id_i"),
                                 run.read(tap, "pairs", "id_j"))
            ok = (ii >= 0) & (jj >= 0)
            values = sc.coordination(len(pos), ii[ok], jj[ok])
        elif fld == "z":
            values = pos[:, 2]
        elif fld == "radius":
            values = rad
        elif fld == "speed":
            values = np.linalg.norm(run.read(tap, "particles", "velocity"), axis=1)
        else:
            since = opts.since if opts.since is not None else previous(run, tap)
            run.check_tap(since, "--since")
            values = np.linalg.norm(displacement(run, tap, since, opts.lab_frame), axis=1)
        rng = colour_ranges(run, fld, over, opts.lab_frame, stage)
        frame.bead_field = values
        spec.colour = sc.ColourRange(rng["lo"], rng["hi"], label, units)
    elif opts.scene in ("forces", "sliding"):
        p0, p1, fn = contact_segments(run, tap)
        frame.seg_i, frame.seg_j, frame.force_n = p0, p1, fn
        if opts.scene == "forces":
            rng = colour_ranges(run, "force", over, stage=stage)
            spec.colour = sc.ColourRange(0.0, rng["hi"], "normal force f_n", "N")
            spec.min_force = opts.min_force * rng["mean"]
            frame.notes.append(f"tubes: f_n >= {opts.min_force:g} x the run's mean f_n "
                               f"({spec.min_force:.3g} N)")
        else:
            n_pairs = len(run.read(tap, "pairs", "id_i"))
            stored = run.stored_events(tap, n_pairs, len(fn) - n_pairs)
            if stored is not None:
                frame.slid, frame.created = stored
                source = "contact analysis in run.h5"
            else:
                since, ev = run.yields(tap)
                if len(ev.slid) not in (n_pairs, len(fn)):
                    raise DataError(f"{run.layout.h5}: state {tap:06d} has {len(fn)} contacts, "
                                    f"the yield detection {len(ev.slid)}")
                pad = np.zeros(len(fn) - len(ev.slid), bool)  # untested wall contacts
                frame.slid = np.concatenate([ev.slid, pad])
                frame.created = np.concatenate([ev.created, pad])
                source = f"detected against state {since}"
                if len(pad):
                    source += " (pairs only)"
            n = len(fn)
            frame.notes.append(f"slid: {int(frame.slid.sum())} of {n} contacts "
                               f"({100.0 * frame.slid.mean() if n else 0.0:.2f} %), {source}")
            if frame.created is not None:
                frame.notes.append(f"new: {int(frame.created.sum())} contacts")
    else:
        since = opts.since if opts.since is not None else previous(run, tap)
        run.check_tap(since, "--since")
        frame.displacement = displacement(run, tap, since, opts.lab_frame)
        rng = colour_ranges(run, "displacement", over, opts.lab_frame, stage)
        spec.colour = sc.ColourRange(0.0, rng["hi"], "displacement |u|", "m")
        frame.notes.append(f"displacement since state {since}"
                           + ("" if opts.lab_frame else ", affine part removed"))
    return frame, spec


def render_tap(run: RunView, tap: int, opts: RenderOptions, out: Path) -> dict[str, float]:
    """Render one kept state of ``run`` to the PNG file ``out``."""
    frame, spec = prepare(run, tap, opts)
    return scene_render.render_png(frame, spec, out, opts.size)


def default_png(run: RunView, tap: int, opts: RenderOptions) -> Path:
    """``RUN/figures/scenes/<scene>[_<field>]_TTTTTT.png``."""
    name = opts.scene + (f"_{opts.field}" if opts.scene == "pile" else "")
    return run.scene_dir / f"{name}_{tap:06d}.png"


def export_vtk(run: RunView, taps: Sequence[int], outdir: Path) -> list[Path]:
    """Write beads (.vtu), contacts (.vtp), walls and .pvd series for ``taps`` into ``outdir``."""
    outdir.mkdir(parents=True, exist_ok=True)
    written = [vx.write_box_vtp(outdir / "cell.vtp", run.box().bounds)]
    beads, contacts = [], []
    for tap in taps:
        run.check_tap(tap)
        pos = run.read(tap, "particles", "position")
        ids = run.read(tap, "particles", "id")
        data: dict[str, np.ndarray] = {"id": ids}
        if run.has(tap, "particles", "velocity"):
            data["velocity"] = run.read(tap, "particles", "velocity")
        if run.has(tap, "particles", "loaded"):  # the beads carrying the overburden
            data["loaded"] = run.read(tap, "particles", "loaded")
        id_i, id_j = run.read(tap, "pairs", "id_i"), run.read(tap, "pairs", "id_j")
        ii, jj = pair_index(ids, id_i, id_j)
        ok = (ii >= 0) & (jj >= 0)
        data["coordination"] = sc.coordination(len(pos), ii[ok], jj[ok])
        bname = f"beads_{tap:06d}.vtu"
        written.append(vx.write_beads_vtu(outdir / bname, pos,
                                          run.read(tap, "particles", "radius"), data))
        # Pairs then wall contacts, far ends at their nearest periodic image, as drawn.
        p0, p1, fmag = contact_segments(run, tap)
        n_pairs = len(id_i)
        fvec = [run.read(tap, "pairs", "force_normal").reshape(-1, 3)]
        if len(fmag) > n_pairs:
            fvec.append(run.read(tap, "walls", "force_normal").reshape(-1, 3))
        cdata: dict[str, np.ndarray] = {
            "force_normal": np.concatenate(fvec), "force_normal_magnitude": fmag,
            "wall": np.arange(len(fmag)) >= n_pairs}
        stored = run.stored_events(tap, n_pairs, len(fmag) - n_pairs)
        if stored is not None:
            cdata["slid"] = stored[0]
            if stored[1] is not None:
                cdata["created"] = stored[1]
        cname = f"contacts_{tap:06d}.vtp"
        written.append(vx.write_contacts_vtp(outdir / cname, p0, p1, cdata))
        beads.append((float(tap), bname))
        contacts.append((float(tap), cname))
    written.append(vx.write_pvd(outdir / "beads.pvd", beads))
    written.append(vx.write_pvd(outdir / "contacts.pvd", contacts))
    written.append(vx.write_units(outdir))
    return written


def render_movie(run: RunView, taps: Sequence[int], opts: RenderOptions, out: Path,
                 fps: float = 5.0) -> int:
    """Render ``taps`` into one GIF (Pillow) or MP4 (ffmpeg); returns the frame count."""
    taps = list(taps)
    kept = run.taps()
    needs_previous = opts.scene in ("displacement", "sliding") or (
        opts.scene == "pile" and opts.field == "displacement")
    if needs_previous and opts.since is None and taps and taps[0] == kept[0]:
        taps = taps[1:]  # the first kept state has nothing before it to compare with
    if not taps:
        raise InputError("--taps", "", f"at least one kept state after the first for a "
                         f"{opts.scene} movie")

    def frames() -> Iterator[np.ndarray]:
        for tap in taps:
            frame, spec = prepare(run, tap, opts, shown=taps)
            yield scene_render.render_image(frame, spec, opts.size)

    if out.suffix.lower() == ".gif":
        return scene_render.write_gif(frames(), out, fps)
    try:
        return scene_render.write_mp4(frames(), out, fps)
    except FileNotFoundError as exc:
        raise InputError("--movie", str(out), f"a .gif file ({exc})") from None


def tap_range(text: str, kept: Sequence[int]) -> list[int]:
    """``A:B`` (inclusive, kept states only), ``A:B:K`` (every K-th kept state) or ``all``."""
    if text == "all":
        return list(kept)
    parts = text.split(":")
    try:
        nums = [int(p) if p else None for p in parts]
    except ValueError:
        raise InputError("--taps", text, "A:B or A:B:K with integers, or all") from None
    if len(nums) not in (2, 3):
        raise InputError("--taps", text, "A:B or A:B:K with integers, or all")
    a = nums[0] if nums[0] is not None else min(kept, default=0)
    b = nums[1] if nums[1] is not None else max(kept, default=0)
    step = nums[2] if len(nums) == 3 and nums[2] is not None else 1
    if step < 1:
        raise InputError("--taps", text, "a step K >= 1")
    chosen = [t for t in kept if a <= t <= b][::step]
    if not chosen:
        raise InputError("--taps", text, f"a range holding kept states {span(kept)}")
    return chosen


def render_run(root: str | Path, opts: RenderOptions, tap: int | None = None,
               out: Path | None = None, movie: Path | None = None, taps: str | None = None,
               fps: float = 5.0, vtk: Path | None = None, vtk_only: bool = False) -> dict:
    """What ``taplab render`` does: one PNG, or a movie, and/or VTK files of a run.

    Parameters
    ----------
    root
        The run directory.
    opts
        What to draw.
    tap
        The kept state of the PNG (and of the VTK files without ``taps``); default the last.
    out
        The PNG file; default :func:`default_png`.
    movie
        Write this ``.gif`` / ``.mp4`` over ``taps`` (default all kept states) instead of a PNG.
    taps
        ``A:B[:K]`` or ``all`` (:func:`tap_range`).
    fps
        Movie frames per second.
    vtk
        Also write VTK files of ``taps`` (default ``tap``) into this directory.
    vtk_only
        Write the VTK files only, render nothing (no OpenGL needed).

    Returns
    -------
    dict
        ``png`` and ``drawn`` (counts), or ``movie``, ``frames`` and ``last_tap``; ``vtk``
        (the files written) when asked.
    """
    opts.validate()
    if fps <= 0:
        raise InputError("--fps", fps, "> 0")
    if vtk_only and vtk is None:
        raise InputError("--vtk-only", True, "together with --vtk DIR")
    if movie is not None and movie.suffix.lower() not in (".gif", ".mp4"):
        raise InputError("--movie", str(movie), "a file name ending in .gif or .mp4")
    done: dict = {}
    with RunView(root) as run:
        kept = run.taps()
        if not kept:
            raise DataError(f"{run.layout.h5}: no kept state under /states")
        tap = run.check_tap(tap if tap is not None else kept[-1])
        try:
            if vtk_only:
                pass
            elif movie is not None:
                shown = tap_range(taps or "all", kept)
                done.update(movie=movie, frames=render_movie(run, shown, opts, movie, fps),
                            last_tap=shown[-1])
            else:
                png = out or default_png(run, tap, opts)
                done.update(png=png, drawn=render_tap(run, tap, opts, png))
            if vtk is not None:
                done["vtk"] = export_vtk(run, tap_range(taps, kept) if taps else [tap], vtk)
        except sc.RenderUnavailable as exc:
            raise ConfigError(f"cannot render off-screen here: {exc}") from None
    return done
