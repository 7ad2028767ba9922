"""Drawing the scenes of :mod:`taplab.analysis.scenes` off-screen with pyvista: PNG, movies.

Every scene draws the cell walls translucent and can clip the pack with an axis-aligned plane.
Clipping happens on the centres *before* any glyph is built, so a half-clipped 50,000-bead
frame costs half the triangles. Colour ranges come with the scene's
:class:`~taplab.analysis.scenes.SceneSpec`, never from the frame itself, so that frames of one
run share one scale.

Rendering needs an OpenGL context. :func:`offscreen_plotter` selects the EGL window before VTK
is first imported (no X server needed) and raises
:class:`~taplab.analysis.scenes.RenderUnavailable` when no context can be created.
"""

from __future__ import annotations

import functools
import os
import shutil
import subprocess
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis.scenes import (
    GLYPH_LIMIT,
    Box,
    ColourRange,
    Frame,
    RenderUnavailable,
    SceneSpec,
    clip_segments,
    force_radius,
    tube_mesh,
    wall_quads,
)
from taplab.workflow import store


def offscreen_plotter(size: tuple[int, int]) -> Any:
    """A pyvista ``Plotter`` that renders without a display.

    The EGL window is chosen through ``VTK_DEFAULT_OPENGL_WINDOW`` before VTK is imported
    here, unless the caller chose another (e.g. OSMesa) already.

    Raises
    ------
    RenderUnavailable
        When VTK cannot create an off-screen OpenGL context.
    """
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        import pyvista as pv
    except ImportError as exc:  # pragma: no cover - pyvista is a declared dependency
        raise RenderUnavailable(f"pyvista cannot be imported: {exc}") from exc
    try:
        plotter = pv.Plotter(off_screen=True, window_size=list(size))
        plotter.set_background("white")
        return plotter
    except Exception as exc:  # VTK raises plain RuntimeErrors or segfault-free failures
        raise RenderUnavailable(f"no off-screen OpenGL context: {exc}") from exc


_PROBE = """
import numpy as np
from taplab.analysis import scene_render
p = scene_render.offscreen_plotter((32, 32))
import pyvista as pv
p.add_mesh(pv.Sphere(), color="red")
img = np.asarray(p.screenshot(return_img=True), dtype=float)
p.close()
print("blank" if img.size == 0 or img.std() == 0 else "ok")
"""


@functools.cache
def can_render(timeout_s: float = 120.0) -> tuple[bool, str]:
    """Whether an off-screen frame can be made here, and why not (asked once per process).

    The probe runs in a child process: a broken OpenGL stack can abort the process that
    tries it, which must not take a test session or a report down with it.
    """

    env = dict(os.environ)
    env.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")
    try:
        res = subprocess.run([sys.executable, "-c", _PROBE], capture_output=True, text=True,
                             timeout=timeout_s, env=env)
    except subprocess.TimeoutExpired:
        return False, f"off-screen probe did not finish in {timeout_s:g} s"
    lines = res.stdout.strip().splitlines()
    if res.returncode != 0 or not lines:
        tail = (res.stderr.strip().splitlines() or ["no output"])[-1]
        return False, f"off-screen probe failed (exit {res.returncode}): {tail}"
    if lines[-1] != "ok":
        return False, "off-screen frame came back blank"
    return True, ""


_SPHERES: dict[int, Any] = {}


def _unit_sphere(resolution: int) -> Any:
    """Glyph source, built once per resolution for the whole process (movies reuse it)."""
    if resolution not in _SPHERES:
        import pyvista as pv

        _SPHERES[resolution] = pv.Sphere(radius=1.0, theta_resolution=resolution,
                                         phi_resolution=resolution)
    return _SPHERES[resolution]


def _add_beads(plotter: Any, position: np.ndarray, radius: np.ndarray,
               values: np.ndarray | None, colour: ColourRange | None, *, style: str = "auto",
               opacity: float = 1.0, cmap: str = "viridis", flat_colour: str = "lightgrey",
               show_bar: bool = True) -> None:
    import pyvista as pv

    if len(position) == 0:
        return
    cloud = pv.PolyData(np.asarray(position, dtype=float))
    cloud["radius"] = np.asarray(radius, dtype=float)
    kw: dict[str, Any] = {"opacity": opacity, "smooth_shading": True}
    if values is not None and colour is not None:
        cloud["value"] = np.asarray(values, dtype=float)
        kw.update(scalars="value", clim=(colour.lo, colour.hi), cmap=cmap,
                  show_scalar_bar=show_bar,
                  scalar_bar_args=_bar_args(colour.title, plotter.window_size[0]))
    else:
        kw.update(color=flat_colour, show_scalar_bar=False)
    if style == "auto":
        style = "glyph" if len(position) <= GLYPH_LIMIT else "imposter"
    if style == "glyph":
        res = 12 if len(position) <= 2_000 else 8
        mesh = cloud.glyph(geom=_unit_sphere(res), scale="radius", orient=False, factor=1.0)
        plotter.add_mesh(mesh, **kw)
    elif style == "imposter":
        kw.pop("smooth_shading")
        # Shaded sphere imposters come out black when translucent (VTK 9.7, Mesa); a
        # translucent context layer is drawn as soft Gaussian splats of the same size instead.
        actor = plotter.add_mesh(cloud, style="points_gaussian",
                                 render_points_as_spheres=opacity >= 1.0, emissive=False, **kw)
        actor.mapper.scale_array = "radius"
        actor.mapper.scale_factor = 1.0
    else:
        raise ValueError(f"bead style must be auto, glyph or imposter, got {style!r}")


def _bar_args(title: str, width_px: int = 800) -> dict[str, Any]:
    # Horizontal along the bottom, so that a long title with its unit fits. Small frames get
    # fewer labels so that the numbers do not run into each other.
    small = width_px < 400
    return {"title": title, "vertical": False, "fmt": "%.2g" if small else "%.3g",
            "color": "black", "position_x": 0.15, "position_y": 0.015, "width": 0.7,
            "height": 0.075, "title_font_size": 14, "label_font_size": 12,
            "n_labels": 3 if small else 5}


def _add_key(plotter: Any, entries: list[tuple[str, str]]) -> None:
    """A legend of coloured words at the bottom right (pyvista's legend clips its text)."""
    w, h = plotter.window_size
    size = 10 if w >= 400 else 6
    for k, (label, colour) in enumerate(reversed(entries)):
        plotter.add_text(label, position=(0.62 * w, 0.02 * h + k * 3.0 * size),
                         font_size=size, color=colour)


def _lift_bar_titles(plotter: Any) -> None:
    """Move each colour bar's title above its labels (VTK draws them on top of each other)."""
    w, h = plotter.window_size
    for bar in plotter.scalar_bars.values():
        title = bar.GetTitle()
        if not title:
            continue
        bar.SetTitle("")
        text = plotter.add_text(title, position=(0.5 * w, 0.1 * h),
                                font_size=9 if w >= 400 else 6, color="black")
        text.GetTextProperty().SetJustificationToCentered()


def _add_tubes(plotter: Any, p0: np.ndarray, p1: np.ndarray, radius: np.ndarray,
               values: np.ndarray | None, colour: ColourRange | None, *, cmap: str = "inferno_r",
               flat_colour: str = "red", sides: int = 6) -> None:
    import pyvista as pv

    if len(p0) == 0:
        return
    geo = tube_mesh(p0, p1, radius, sides=sides, scalars=values)
    mesh = pv.PolyData(geo["points"], faces=geo["faces"])
    mesh.point_data["Normals"] = geo["normals"]
    mesh.point_data.active_normals_name = "Normals"
    if values is not None and colour is not None:
        mesh.point_data["value"] = geo["scalars"]
        plotter.add_mesh(mesh, scalars="value", clim=(colour.lo, colour.hi), cmap=cmap,
                         smooth_shading=True,
                         scalar_bar_args=_bar_args(colour.title, plotter.window_size[0]))
    else:
        plotter.add_mesh(mesh, color=flat_colour, smooth_shading=True)


def _add_lines(plotter: Any, p0: np.ndarray, p1: np.ndarray, colour: str = "grey",
               opacity: float = 0.35) -> None:
    import pyvista as pv

    if len(p0) == 0:
        return
    m = len(p0)
    pts = np.concatenate([p0, p1])
    lines = np.column_stack([np.full(m, 2), np.arange(m), np.arange(m) + m]).reshape(-1)
    plotter.add_mesh(pv.PolyData(pts, lines=lines), color=colour, opacity=opacity,
                     line_width=1)


def _add_walls(plotter: Any, box: Box, opacity: float = 0.12) -> None:
    import pyvista as pv

    quads = wall_quads(box)
    if quads:
        pts = np.concatenate(list(quads.values()))
        faces = np.column_stack([np.full(len(quads), 4),
                                 np.arange(4 * len(quads)).reshape(-1, 4)]).reshape(-1)
        plotter.add_mesh(pv.PolyData(pts, faces=faces), color="lightsteelblue",
                         opacity=opacity, show_edges=False)
    # The window's edges, solid or periodic, so that the eye knows where the cell is.
    plotter.add_mesh(pv.Box(bounds=box.bounds).extract_feature_edges(), color="slategrey",
                     line_width=1)


def _place_camera(plotter: Any, box: Box, azimuth: float = 25.0, elevation: float = 15.0) -> None:
    # The camera depends on the walls only, never on the beads shown, so that frames of one
    # run line up pixel for pixel.
    c = box.centre
    plotter.camera.focal_point = tuple(c)
    plotter.camera.position = tuple(c - np.array([0.0, 1.0, 0.0]))
    plotter.camera.up = (0.0, 0.0, 1.0)
    plotter.camera.azimuth = azimuth
    plotter.camera.elevation = elevation
    plotter.renderer.ResetCamera(*box.bounds)
    plotter.camera.zoom(0.95)
    # Lift the cell off the colour bar at the bottom of the frame.
    plotter.camera.SetWindowCenter(0.0, -0.12)


def draw(plotter: Any, frame: Frame, spec: SceneSpec) -> dict[str, float]:
    """Add the actors of one scene to ``plotter``; returns counts of what was drawn."""
    import pyvista as pv

    keep = spec.clip.mask(frame.position) if spec.clip else np.ones(len(frame.position), bool)
    pos = frame.position[keep]
    rad = frame.radius[keep]
    r_mean = float(np.mean(frame.radius)) if len(frame.radius) else 0.0
    stats: dict[str, float] = {"beads": float(keep.sum())}
    _add_walls(plotter, spec.box)

    if spec.scene == "pile":
        if frame.bead_field is None or spec.colour is None:
            raise ValueError("the pile scene needs a bead field and its colour range")
        _add_beads(plotter, pos, rad, frame.bead_field[keep], spec.colour,
                   style=spec.bead_style)
    elif spec.scene in ("forces", "sliding"):
        if frame.seg_i is None or frame.seg_j is None or frame.force_n is None:
            raise ValueError(f"the {spec.scene} scene needs contact end points and |f_n|")
        seg = clip_segments(spec.clip, frame.seg_i, frame.seg_j)
        stats["contacts"] = float(seg.sum())
        r_max = spec.tube_radius or 0.4 * r_mean
        if spec.scene == "forces":
            if spec.colour is None:
                raise ValueError("the forces scene needs a colour range for |f_n|")
            strong = seg & (frame.force_n >= spec.min_force)
            stats["drawn"] = float(strong.sum())
            fn = frame.force_n[strong]
            _add_beads(plotter, pos, 0.98 * rad, None, None, style=spec.bead_style,
                       opacity=0.08, flat_colour="lightgrey")
            _add_tubes(plotter, frame.seg_i[strong], frame.seg_j[strong],
                       force_radius(fn, spec.colour, r_max), fn, spec.colour)
        else:
            if frame.slid is None:
                raise ValueError("the sliding scene needs the slid mask of the tap")
            slid = seg & frame.slid
            new = seg & frame.created & ~frame.slid if frame.created is not None \
                else np.zeros_like(slid)
            rest = seg & ~slid & ~new
            stats["drawn"] = float(slid.sum())
            _add_lines(plotter, frame.seg_i[rest], frame.seg_j[rest])
            _add_tubes(plotter, frame.seg_i[slid], frame.seg_j[slid],
                       np.full(int(slid.sum()), 0.6 * r_max), None, None, flat_colour="red")
            legend = [("slid in this tap", "red"), ("held", "dimgrey")]
            if new.any():
                stats["new"] = float(new.sum())
                _add_tubes(plotter, frame.seg_i[new], frame.seg_j[new],
                           np.full(int(new.sum()), 0.4 * r_max), None, None,
                           flat_colour="orange")
                legend.insert(1, ("new in this tap", "darkorange"))
            _add_key(plotter, legend)
    else:  # displacement
        if frame.displacement is None or spec.colour is None:
            raise ValueError("the displacement scene needs displacements and a colour range")
        u = frame.displacement[keep]
        umag = np.linalg.norm(u, axis=1)
        scale = spec.arrow_scale or 2.0 * r_mean / spec.colour.hi
        # Arrows under 2 % of the scale are invisible anyway; skipping them saves glyphs.
        moving = umag > 0.02 * spec.colour.hi
        stats["drawn"] = float(moving.sum())
        _add_beads(plotter, pos, rad, None, None, style=spec.bead_style, opacity=0.15)
        if moving.any():
            cloud = pv.PolyData(pos[moving])
            cloud["u"] = u[moving]
            # Arrows saturate at the top of the scale, like the colours do.
            cloud["length"] = np.minimum(umag[moving], spec.colour.hi) * scale
            cloud["value"] = umag[moving]
            arrow = _arrow()
            arrows = cloud.glyph(geom=arrow, orient="u", scale="length", factor=1.0)
            plotter.add_mesh(arrows, scalars="value", clim=(spec.colour.lo, spec.colour.hi),
                             cmap="plasma", scalar_bar_args=_bar_args(spec.colour.title,
                                                             plotter.window_size[0]))
    text = "\n".join(t for t in [frame.title, *frame.notes] if t)
    if text:
        plotter.add_text(text, position="upper_left", font_size=9, color="black")
    _lift_bar_titles(plotter)
    _place_camera(plotter, spec.box)
    return stats


_ARROW: list[Any] = []


def _arrow() -> Any:
    if not _ARROW:
        import pyvista as pv

        _ARROW.append(pv.Arrow(tip_length=0.3, tip_radius=0.12, shaft_radius=0.04,
                               tip_resolution=8, shaft_resolution=8))
    return _ARROW[0]


def render_png(frame: Frame, spec: SceneSpec, out: str | os.PathLike[str],
               size: tuple[int, int] = (800, 800)) -> dict[str, float]:
    """Render one frame off-screen into the PNG file ``out``; returns :func:`draw`'s counts."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plotter = offscreen_plotter(size)
    try:
        stats = draw(plotter, frame, spec)
        plotter.screenshot(str(out))
    finally:
        plotter.close()
    return stats


def render_image(frame: Frame, spec: SceneSpec,
                 size: tuple[int, int] = (800, 800)) -> np.ndarray:
    """Render one frame off-screen and return it as an (h, w, 3) uint8 array."""
    plotter = offscreen_plotter(size)
    try:
        draw(plotter, frame, spec)
        img = plotter.screenshot(return_img=True)
    finally:
        plotter.close()
    return np.asarray(img)


def write_gif(images: Iterable[np.ndarray], out: str | os.PathLike[str],
              fps: float = 5.0) -> int:
    """Write RGB frames as an animated GIF with Pillow (brought in by matplotlib).

    pyvista's own ``open_gif`` needs imageio, which taplab does not depend on. Frames may
    come from a generator: each is reduced to a 1-byte palette image as it arrives, so a long
    movie holds a third of its RGB size in memory. Returns the number of frames.
    """
    from PIL import Image

    # One shared palette would flicker less, but a palette per frame keeps the colours of
    # the scale bar exact on every frame, which is what the fixed scale is for.
    frames = [Image.fromarray(np.asarray(im, dtype=np.uint8)).convert(
        "P", palette=Image.Palette.ADAPTIVE, colors=255) for im in images]
    if not frames:
        raise ValueError("a movie needs at least one frame")
    with store.atomic_path(out) as tmp:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                       duration=round(1000.0 / fps), loop=0, optimize=False)
    return len(frames)


def write_mp4(images: Iterable[np.ndarray], out: str | os.PathLike[str],
              fps: float = 5.0) -> int:
    """Write RGB frames as an H.264 MP4 through matplotlib's ffmpeg writer, one at a time.

    Returns the number of frames.

    Raises
    ------
    FileNotFoundError
        When no ``ffmpeg`` executable is on the PATH.
    """

    if shutil.which("ffmpeg") is None:
        raise FileNotFoundError("ffmpeg is not installed; write a .gif instead")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter

    frames = iter(images)
    first = next(frames, None)
    if first is None:
        raise ValueError("a movie needs at least one frame")
    h, w = first.shape[:2]
    fig = plt.figure(figsize=(w / 100, h / 100), dpi=100)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    shown = ax.imshow(first)
    writer = FFMpegWriter(fps=fps)
    count = 0
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    with writer.saving(fig, str(out), dpi=100):
        for im in _chain(first, frames):
            shown.set_data(im)
            writer.grab_frame()
            count += 1
    plt.close(fig)
    return count


def _chain(first: np.ndarray, rest: Iterator[np.ndarray]) -> Iterator[np.ndarray]:
    yield first
    yield from rest
