"""Off-screen pyvista scenes of one rest state of the pile.

A scene is built from plain arrays (bead centres and radii, contact end points and normal
forces, a ``slid`` mask, displacements), so that it can be tested without a run directory and
the run-reading glue stays thin (see :mod:`taplab.analysis.cmd_render`).

Four scenes:

``pile``
    beads as spheres coloured by a per-bead field (coordination number, height, speed, ...).
``forces``
    the force network as tubes between bead centres whose radius grows linearly with |f_n|
    and whose colour is |f_n|; only contacts above a force threshold, so strong chains stand out.
``sliding``
    every contact as a thin grey line, the contacts that slid in that tap as red tubes.
``displacement``
    one arrow per bead from the previous kept state to this one, coloured and scaled by |u|.

Every scene draws the cell walls translucent and can clip the pack with an axis-aligned plane.
Clipping happens on the centres *before* any glyph is built, so a half-clipped 50,000-bead
frame costs half the triangles. Colour ranges are passed in (:class:`ColourRange`), never
taken from the frame itself, so that frames of one run share one scale.

Rendering needs an OpenGL context. :func:`offscreen_plotter` selects the EGL window before VTK
is first imported (no X server needed) and raises :class:`RenderUnavailable` when no context
can be created.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SCENES: tuple[str, ...] = ("pile", "forces", "sliding", "displacement")

#: Per-bead fields the ``pile`` scene can colour by: name -> (label, SI unit).
BEAD_FIELDS: dict[str, tuple[str, str]] = {
    "coordination": ("coordination number Z", "1"),
    "z": ("height z", "m"),
    "speed": ("speed |v|", "m/s"),
    "radius": ("radius", "m"),
    "displacement": ("displacement |u| since previous state", "m"),
}

#: Above this many beads (after clipping) spheres are drawn as shaded imposters (one point
#: sprite each, exact silhouette in world units) instead of glyph meshes: glyph triangles cost
#: ~5 s per frame at 50,000 beads here, imposters ~0.3 s (benchmarks/bench_render.py).
GLYPH_LIMIT = 20_000

_AXES = {"x": 0, "y": 1, "z": 2}


class RenderUnavailable(RuntimeError):
    """No off-screen OpenGL context could be created on this machine."""


#: Names of the walls a :class:`Box` can have (the top is open: a free surface or a lid).
WALL_NAMES: tuple[str, ...] = ("bottom", "x_lo", "x_hi", "y_lo", "y_hi")


@dataclass(frozen=True)
class Box:
    """Axis-aligned cell window, in metres, and which of its sides are solid walls.

    Sides not listed in ``walls`` are periodic (or open) and drawn as edges only.
    """

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    walls: tuple[str, ...] = WALL_NAMES

    @property
    def bounds(self) -> tuple[float, float, float, float, float, float]:
        """``(xmin, xmax, ymin, ymax, zmin, zmax)`` as VTK wants them."""
        return (self.lo[0], self.hi[0], self.lo[1], self.hi[1], self.lo[2], self.hi[2])

    @property
    def centre(self) -> np.ndarray:
        return 0.5 * (np.asarray(self.lo) + np.asarray(self.hi))

    @classmethod
    def around(cls, position: np.ndarray, radius: np.ndarray) -> Box:
        """The smallest box holding every bead whole."""
        r = float(np.max(radius)) if len(radius) else 0.0
        lo = np.min(position, axis=0) - r
        hi = np.max(position, axis=0) + r
        return cls(tuple(map(float, lo)), tuple(map(float, hi)))


@dataclass(frozen=True)
class ColourRange:
    """A colour scale fixed for a whole run: limits, a label and the SI unit.

    Parameters
    ----------
    lo, hi
        Values mapped to the two ends of the colour map.
    label
        What is coloured, e.g. ``"|f_n|"``.
    units
        SI unit of the values, shown on the colour bar.
    """

    lo: float
    hi: float
    label: str
    units: str

    def __post_init__(self) -> None:
        if not (np.isfinite(self.lo) and np.isfinite(self.hi)) or self.hi < self.lo:
            raise ValueError(f"colour range of {self.label} must be finite with lo <= hi, "
                             f"got {self.lo}, {self.hi}")
        if self.hi == self.lo:  # a flat field still needs a non-empty scale
            pad = abs(self.lo) * 1e-6 or 1e-30
            object.__setattr__(self, "lo", self.lo - pad)
            object.__setattr__(self, "hi", self.hi + pad)

    @property
    def title(self) -> str:
        unit = "" if self.units == "1" else f" [{self.units}]"
        return f"{self.label}{unit}"


@dataclass(frozen=True)
class Clip:
    """Keep the beads whose centre lies on one side of an axis-aligned plane.

    Parameters
    ----------
    axis
        ``"x"``, ``"y"`` or ``"z"``: the normal of the plane.
    at
        Position of the plane along ``axis``, in metres.
    keep
        ``"above"`` keeps centres with coordinate >= ``at``, ``"below"`` the others.
    """

    axis: str
    at: float
    keep: str = "above"

    def __post_init__(self) -> None:
        if self.axis not in _AXES:
            raise ValueError(f"clip axis must be x, y or z, got {self.axis!r}")
        if self.keep not in ("above", "below"):
            raise ValueError(f"clip keep must be 'above' or 'below', got {self.keep!r}")

    def mask(self, points: np.ndarray) -> np.ndarray:
        """Boolean mask of the points kept."""
        c = np.asarray(points)[:, _AXES[self.axis]]
        return c >= self.at if self.keep == "above" else c < self.at


@dataclass
class Frame:
    """Everything one scene of one rest state can show; arrays in SI units.

    Only ``position`` and ``radius`` are required; each scene says which others it needs.
    """

    position: np.ndarray                      # (n, 3) m
    radius: np.ndarray                        # (n,) m
    bead_field: np.ndarray | None = None      # (n,) values coloured by the pile scene
    seg_i: np.ndarray | None = None           # (m, 3) m, contact end points
    seg_j: np.ndarray | None = None           # (m, 3) m
    force_n: np.ndarray | None = None         # (m,) N, |f_n| per contact
    slid: np.ndarray | None = None            # (m,) bool, contact slid during this tap
    created: np.ndarray | None = None         # (m,) bool, contact made during this tap
    displacement: np.ndarray | None = None    # (n, 3) m, since the previous kept state
    title: str = ""
    notes: list[str] = field(default_factory=list)


# --------------------------------------------------------------------------- geometry (numpy)


def coordination(n_beads: int, index_i: np.ndarray, index_j: np.ndarray) -> np.ndarray:
    """Number of contacts of each bead, from the bead indices (not ids) of each pair."""
    z = np.bincount(np.asarray(index_i, dtype=np.int64), minlength=n_beads)
    z += np.bincount(np.asarray(index_j, dtype=np.int64), minlength=n_beads)
    return z.astype(float)


def remove_affine(position: np.ndarray, displacement: np.ndarray) -> np.ndarray:
    """Displacements minus their least-squares affine part ``u ≈ A x + b``.

    Light scattering and contact sliding see relative motion only; a whole-cell drift or a
    homogeneous compaction would otherwise dominate the arrows.
    """
    x = np.asarray(position, dtype=float)
    u = np.asarray(displacement, dtype=float)
    if len(x) < 4:
        return u - u.mean(axis=0)
    design = np.column_stack([x - x.mean(axis=0), np.ones(len(x))])
    coef, *_ = np.linalg.lstsq(design, u, rcond=None)
    return u - design @ coef


def tube_mesh(p0: np.ndarray, p1: np.ndarray, radius: np.ndarray, sides: int = 6,
              scalars: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Open prisms from ``p0[k]`` to ``p1[k]`` with radius ``radius[k]``, built in numpy.

    Returns the points, VTK face connectivity, point normals (for smooth shading) and the
    per-point copy of ``scalars``. Each tube has its own radius, which ``vtkTubeFilter``
    cannot do without rescaling radii to each frame's own force range.

    Parameters
    ----------
    p0, p1
        (m, 3) end points.
    radius
        (m,) tube radii, same unit as the points.
    sides
        Number of faces around each tube (>= 3).
    scalars
        Optional (m,) value per tube, copied onto its points.
    """
    p0 = np.asarray(p0, dtype=float).reshape(-1, 3)
    p1 = np.asarray(p1, dtype=float).reshape(-1, 3)
    r = np.broadcast_to(np.asarray(radius, dtype=float), (len(p0),))
    m = len(p0)
    if sides < 3:
        raise ValueError("a tube needs at least 3 sides")
    axis = p1 - p0
    length = np.linalg.norm(axis, axis=1)
    t = axis / np.where(length > 0, length, 1.0)[:, None]
    # Any vector not parallel to t gives the ring's plane; pick x unless t is close to x.
    helper = np.zeros_like(t)
    near_x = np.abs(t[:, 0]) > 0.9
    helper[~near_x, 0] = 1.0
    helper[near_x, 1] = 1.0
    u = np.cross(t, helper)
    u /= np.linalg.norm(u, axis=1)[:, None]
    v = np.cross(t, u)
    theta = 2.0 * np.pi * np.arange(sides) / sides
    ring = (np.cos(theta)[None, :, None] * u[:, None, :]
            + np.sin(theta)[None, :, None] * v[:, None, :])            # (m, sides, 3)
    offset = r[:, None, None] * ring
    points = np.concatenate([p0[:, None, :] + offset, p1[:, None, :] + offset], axis=1)
    normals = np.concatenate([ring, ring], axis=1)
    base = (2 * sides * np.arange(m))[:, None]
    j = np.arange(sides)[None, :]
    jn = (j + 1) % sides
    quads = np.stack([base + j, base + jn, base + sides + jn, base + sides + j], axis=-1)
    faces = np.concatenate([np.full((m, sides, 1), 4), quads], axis=-1).reshape(-1)
    out = {
        "points": points.reshape(-1, 3),
        "faces": faces.astype(np.int64),
        "normals": normals.reshape(-1, 3),
    }
    if scalars is not None:
        out["scalars"] = np.repeat(np.asarray(scalars, dtype=float), 2 * sides)
    return out


def force_radius(force_n: np.ndarray, colour: ColourRange, r_max: float) -> np.ndarray:
    """Tube radius growing linearly with |f_n|: ``r_max`` at the top of the run's scale.

    A floor of 5 % of ``r_max`` keeps weak contacts visible as hairlines.
    """
    frac = np.clip(np.asarray(force_n, dtype=float) / colour.hi, 0.0, 1.0)
    return r_max * np.maximum(frac, 0.05)


def clip_segments(clip: Clip | None, p0: np.ndarray, p1: np.ndarray) -> np.ndarray:
    """Mask of the segments whose midpoint the clip keeps (all when ``clip`` is None)."""
    if clip is None:
        return np.ones(len(p0), dtype=bool)
    return clip.mask(0.5 * (np.asarray(p0) + np.asarray(p1)))


# --------------------------------------------------------------------------- pyvista side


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
from taplab.analysis import scenes
p = scenes.offscreen_plotter((32, 32))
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
    import subprocess
    import sys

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


def wall_quads(box: Box) -> dict[str, np.ndarray]:
    """Corner points (4, 3) of each solid wall of ``box``, by wall name."""
    (x0, y0, z0), (x1, y1, z1) = box.lo, box.hi
    quads = {
        "bottom": [(x0, y0, z0), (x1, y0, z0), (x1, y1, z0), (x0, y1, z0)],
        "x_lo": [(x0, y0, z0), (x0, y1, z0), (x0, y1, z1), (x0, y0, z1)],
        "x_hi": [(x1, y0, z0), (x1, y1, z0), (x1, y1, z1), (x1, y0, z1)],
        "y_lo": [(x0, y0, z0), (x1, y0, z0), (x1, y0, z1), (x0, y0, z1)],
        "y_hi": [(x0, y1, z0), (x1, y1, z0), (x1, y1, z1), (x0, y1, z1)],
    }
    return {name: np.asarray(quads[name], dtype=float) for name in box.walls if name in quads}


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


@dataclass
class SceneSpec:
    """How to draw: which scene, the walls, the clip plane and the colour scale.

    Parameters
    ----------
    scene
        One of :data:`SCENES`.
    box
        Cell walls, drawn translucent; also fixes the camera.
    colour
        Colour scale of the scene's field, fixed for the run (ignored by ``sliding``).
    clip
        Optional clip plane applied to bead centres and contact midpoints.
    bead_style
        ``"auto"``, ``"glyph"`` or ``"imposter"``.
    min_force
        ``forces`` scene: contacts with |f_n| below this (N) are not drawn.
    tube_radius
        Radius of the thickest force tube (m); default 0.4 of the mean bead radius.
    arrow_scale
        ``displacement`` scene: arrow length per metre of displacement; default makes the
        top of the colour scale one bead diameter long.
    """

    scene: str
    box: Box
    colour: ColourRange | None = None
    clip: Clip | None = None
    bead_style: str = "auto"
    min_force: float = 0.0
    tube_radius: float | None = None
    arrow_scale: float | None = None

    def __post_init__(self) -> None:
        if self.scene not in SCENES:
            raise ValueError(f"scene must be one of {', '.join(SCENES)}, got {self.scene!r}")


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
    from taplab.workflow import store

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
    import shutil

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
