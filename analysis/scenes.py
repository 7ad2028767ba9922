"""Scenes of one rest state of the pile: what is drawn, as plain arrays and their geometry.

A scene is built from plain arrays (bead centres and radii, contact end points and normal
forces, a ``slid`` mask, displacements), so that it can be tested without a run directory and
the run-reading glue stays thin (:mod:`taplab.analysis.pipeline.render`). This module holds the
scene's description (:class:`Frame`, :class:`SceneSpec`, colour scales, clip planes, walls) and
its geometry in numpy; :mod:`taplab.analysis.scene_render` draws it with pyvista.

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

Rendering needs an OpenGL context: :func:`taplab.analysis.scene_render.offscreen_plotter`
raises :class:`RenderUnavailable` when none can be created.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
