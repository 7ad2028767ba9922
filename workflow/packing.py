"""Packing fractions of a rest state: from the top-surface height, and in a bulk window.

``phi_surface`` is what the experiment's camera measures: the total bead volume divided by the
cell cross-section times the height of the pile's top envelope. The envelope is the mean, over
lateral bins about one bead wide, of the highest bead top in each bin; on a pile a few beads
tall this reads low by about r / h compared with the bulk, as a camera would.

``phi_bulk`` is the solid volume fraction inside a box kept ``margin`` bead diameters away from
the walls, the floor and the top envelope (:func:`bulk_box`), measured by counting which of a
set of sample points fall inside a bead (a KD-tree query). The points are *jittered*: one
uniformly random point in each cell of a regular grid (stratified sampling), drawn from a
fixed seed so that a state always gives the same number. The estimate is unbiased for any
arrangement of the beads; a regular grid (cell centres) is not: on a lattice commensurate with
it every bead meets the grid at the same offset, and the count of grid points inside one bead
(the Gauss sphere problem) is then off the same way for every bead. A simple cubic lattice of
spacing d sampled at 8 points per diameter read 0.547 (and 0.516-0.555 at other offsets)
instead of pi/6 = 0.5236. Jittered sampling's error is random and independent from cell to
cell: at the default 8 points per diameter its standard deviation is at most ~0.013 / sqrt(N),
N the number of beads in the box (measured over seeds on random packs and lattices, against
their exact solid fraction: 1.8e-3 with 27 beads in the box, 8e-4 with 150, 4e-4 with 640),
below the pack-to-pack scatter of a few hundred beads (~0.003).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Window:
    """The simulated window: lateral sizes (m) and which lateral directions are periodic."""

    lx: float
    ly: float
    periodic_x: bool = True
    periodic_y: bool = False
    floor: float = 0.0


def surface_height(position: np.ndarray, radius: np.ndarray, window: Window,
                   bin_size: float | None = None) -> float:
    """Height (m, above the floor) of the top envelope of the pile.

    Parameters
    ----------
    position
        (n, 3) bead centres (m).
    radius
        (n,) bead radii (m).
    window
        The window geometry.
    bin_size
        Lateral bin size; defaults to the mean bead diameter.
    """
    position = np.asarray(position, float)
    radius = np.asarray(radius, float)
    if bin_size is None:
        bin_size = 2.0 * float(radius.mean())
    nx = max(1, round(window.lx / bin_size))
    ny = max(1, round(window.ly / bin_size))
    ix = np.clip((np.mod(position[:, 0], window.lx) / window.lx * nx).astype(int), 0, nx - 1)
    iy = np.clip((position[:, 1] / window.ly * ny).astype(int), 0, ny - 1)
    top = np.full(nx * ny, -np.inf)
    np.maximum.at(top, ix * ny + iy, position[:, 2] + radius)
    top = top[np.isfinite(top)]
    return float(top.mean()) - window.floor


def phi_surface(position: np.ndarray, radius: np.ndarray, window: Window) -> float:
    """Packing fraction from the top-surface height: V_beads / (Lx Ly h)."""
    radius = np.asarray(radius, float)
    vol = float(np.sum(4.0 / 3.0 * math.pi * radius**3))
    h = surface_height(position, radius, window)
    return vol / (window.lx * window.ly * h)


def bulk_box(position: np.ndarray, radius: np.ndarray, window: Window, margin: float = 2.0
             ) -> np.ndarray | None:
    """The (3, 2) bounds [m] of the box whose solid fraction :func:`phi_bulk` measures.

    ``margin`` mean diameters from the floor, from the top envelope (:func:`surface_height`)
    and from each walled side; a periodic direction spans the whole window. ``None`` when the
    pile is too small to hold such a box.
    """
    position = np.asarray(position, float)
    radius = np.asarray(radius, float)
    m = margin * 2.0 * float(radius.mean())
    h = surface_height(position, radius, window)
    x0, x1 = (0.0, window.lx) if window.periodic_x else (m, window.lx - m)
    y0, y1 = (0.0, window.ly) if window.periodic_y else (m, window.ly - m)
    z0, z1 = window.floor + m, window.floor + h - m
    if x1 <= x0 or y1 <= y0 or z1 <= z0:
        return None
    return np.array([[x0, x1], [y0, y1], [z0, z1]])


#: Seed of the jittered sample points of :func:`phi_bulk` (fixed: one state, one number).
SAMPLE_SEED = 20040123


def phi_bulk(position: np.ndarray, radius: np.ndarray, window: Window, margin: float = 2.0,
             points_per_diameter: int = 8, seed: int = SAMPLE_SEED) -> float:
    """Solid fraction in a box ``margin`` mean diameters away from walls, floor and surface.

    One uniformly random point per cell of a grid of ``points_per_diameter`` cells per mean
    diameter (jittered sampling, module docstring): unbiased for any arrangement of the beads,
    with a standard deviation of at most ~0.013 / sqrt(N) for N beads in the box at 8 points per
    diameter. Returns NaN when the pile is too small to hold such a box.
    """
    bounds = bulk_box(position, radius, window, margin)
    if bounds is None:
        return math.nan
    return phi_in_box(position, radius, window, bounds, points_per_diameter, seed)


def phi_in_box(position: np.ndarray, radius: np.ndarray, window: Window, bounds: np.ndarray,
               points_per_diameter: int = 8, seed: int = SAMPLE_SEED) -> float:
    """Solid fraction inside the box ``bounds`` ((3, 2), m), by jittered sampling.

    The estimator of :func:`phi_bulk` on a box given by the caller: the same box and seed on
    two states of the same beads (so the same mean diameter, which sets the grid) compare
    them at the same sample points, so the sampling error of their difference comes only
    from the beads that moved.
    """
    position = np.asarray(position, float)
    radius = np.asarray(radius, float)
    bounds = np.asarray(bounds, float)
    d = 2.0 * float(radius.mean())
    lo, hi = bounds[:, 0], bounds[:, 1]
    counts = np.array([max(1, round((b - a) / (d / points_per_diameter))) for a, b in bounds])
    size = (hi - lo) / counts
    rng = np.random.default_rng(seed)
    # the sample point of every cell, as an (nx, ny, nz, 3) array
    pts = lo + (np.stack(np.meshgrid(*(np.arange(n) for n in counts), indexing="ij"), axis=-1)
                + rng.random((*counts, 3))) * size
    periodic = np.array([window.periodic_x, window.periodic_y, False])
    period = np.array([window.lx, window.ly, np.inf])
    cen = position.copy()
    cen[:, periodic] = lo[periodic] + np.mod(cen[:, periodic] - lo[periodic], period[periodic])
    near = np.all((cen > lo - radius[:, None]) | periodic, axis=1) & \
        np.all((cen < hi + radius[:, None]) | periodic, axis=1)
    cen, rad = cen[near], radius[near]
    inside = np.zeros(int(np.prod(counts)), bool)
    pts = pts.reshape(-1, 3)
    reach = np.ceil(float(radius.max()) / size).astype(int) + 1
    offsets = np.stack(np.meshgrid(*(np.arange(-k, k + 1) for k in reach), indexing="ij"),
                       axis=-1).reshape(-1, 3)
    # only the cells some point of which can lie within r_max of the bead's own cell
    gap = np.maximum(np.abs(offsets) - 1, 0) * size
    offsets = offsets[np.einsum("mk,mk->m", gap, gap) < float(radius.max()) ** 2]
    stride = np.array([counts[1] * counts[2], counts[2], 1])
    for c0 in range(0, len(cen), 64):
        c, r = cen[c0:c0 + 64], rad[c0:c0 + 64]
        idx = np.floor((c - lo) / size).astype(int)[:, None, :] + offsets[None]
        idx[..., periodic] %= counts[periodic]
        ok = np.all((idx >= 0) & (idx < counts), axis=-1)
        flat = np.where(ok, idx @ stride, 0)
        sep = pts[flat] - c[:, None, :]
        for axis in np.flatnonzero(periodic):  # minimum image across the periodic seam
            sep[..., axis] -= period[axis] * np.round(sep[..., axis] / period[axis])
        hit = ok & (np.einsum("bmk,bmk->bm", sep, sep) < (r * r)[:, None])
        inside[flat[hit]] = True
    return float(inside.mean())
