"""Packing fractions of a rest state: from the top-surface height, and in a bulk window.

``phi_surface`` is what the experiment's camera measures: the total bead volume divided by the
cell cross-section times the height of the pile's top envelope. The envelope is the mean, over
lateral bins about one bead wide, of the highest bead top in each bin; on a pile a few beads
tall this reads low by about r / h compared with the bulk, as a camera would.

``phi_bulk`` is the solid volume fraction inside a box kept ``margin`` bead diameters away from
the walls, the floor and the top envelope, measured by counting which points of a regular grid
fall inside a bead (a KD-tree query; the grid error is far below the sampling noise of a few
hundred beads).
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


def phi_bulk(position: np.ndarray, radius: np.ndarray, window: Window, margin: float = 2.0,
             points_per_diameter: int = 8) -> float:
    """Solid fraction in a box ``margin`` mean diameters away from walls, floor and surface.

    Returns NaN when the pile is too small to hold such a box.
    """
    from scipy.spatial import cKDTree

    position = np.asarray(position, float)
    radius = np.asarray(radius, float)
    d = 2.0 * float(radius.mean())
    h = surface_height(position, radius, window)
    m = margin * d
    x0, x1 = (0.0, window.lx) if window.periodic_x else (m, window.lx - m)
    y0, y1 = (0.0, window.ly) if window.periodic_y else (m, window.ly - m)
    z0, z1 = window.floor + m, window.floor + h - m
    if x1 <= x0 or y1 <= y0 or z1 <= z0:
        return math.nan
    step = d / points_per_diameter

    def axis(a: float, b: float) -> np.ndarray:
        n = max(1, round((b - a) / step))
        return a + (np.arange(n) + 0.5) * (b - a) / n

    gx, gy, gz = np.meshgrid(axis(x0, x1), axis(y0, y1), axis(z0, z1), indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    # Periodic along x only: the tree wants every axis periodic, so the others get a box far
    # larger than the data (no wrap can occur there).
    big = 1e3 * max(window.lx, window.ly, h + window.floor, 1.0)
    shift = np.array([0.0, big / 2, big / 2])
    box = [window.lx if window.periodic_x else big, window.ly if window.periodic_y else big, big]
    cen = position + shift
    if window.periodic_x:
        cen[:, 0] = np.mod(cen[:, 0], window.lx)
    if window.periodic_y:
        cen[:, 1] = np.mod(cen[:, 1], window.ly)
    tree = cKDTree(cen, boxsize=box)
    r_max = float(radius.max())
    # A grid point can lie inside at most a few overlapping beads; 8 neighbours is ample.
    dist, idx = tree.query(pts + shift, k=min(8, len(cen)), distance_upper_bound=r_max)
    dist, idx = np.atleast_2d(dist.T).T, np.atleast_2d(idx.T).T
    r_pad = np.append(radius, 0.0)
    inside = np.any(dist < r_pad[idx], axis=1)
    return float(inside.mean())
