"""The cell walls of the simulated window as one triangulated mesh (STL, metres, via meshio).

All walls form a single mesh so that one ``fix move/mesh`` moves the whole cell rigidly, as the
piezo does, and one ``fix mesh/surface/stress`` reports the total wall force.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from taplab.workflow.scene import Scene


def _rectangle(origin: np.ndarray, u: np.ndarray, v: np.ndarray, size: float
               ) -> tuple[np.ndarray, np.ndarray]:
    nu = max(1, math.ceil(np.linalg.norm(u) / size))
    nv = max(1, math.ceil(np.linalg.norm(v) / size))
    i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
    pts = origin + np.outer(i.ravel() / nu, u) + np.outer(j.ravel() / nv, v)

    def idx(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return a * (nv + 1) + b

    a, b = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = a.ravel(), b.ravel()
    tri = np.concatenate([np.stack([idx(a, b), idx(a + 1, b), idx(a + 1, b + 1)], axis=1),
                          np.stack([idx(a, b), idx(a + 1, b + 1), idx(a, b + 1)], axis=1)])
    return pts, tri


def cell_geometry(scene: Scene, height_m: float) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Points (m), triangles and a wall name per triangle of the window's walls.

    Parameters
    ----------
    scene
        The scene (window size, periodicity).
    height_m
        Height of the side walls (they must reach above the insertion region).
    """
    lx, ly = scene.cell.window(scene.beads)
    size = 2.0 * scene.beads.diameter_m
    ex, ey, ez = np.eye(3)
    walls: list[tuple[str, np.ndarray, np.ndarray, np.ndarray]] = [
        ("bottom", np.zeros(3), lx * ex, ly * ey)]
    if not scene.cell.periodic_x:
        walls += [("x_lo", np.zeros(3), ly * ey, height_m * ez),
                  ("x_hi", lx * ex, ly * ey, height_m * ez)]
    if not scene.cell.periodic_y:
        walls += [("y_lo", np.zeros(3), lx * ex, height_m * ez),
                  ("y_hi", ly * ey, lx * ex, height_m * ez)]
    pts, tris, names = [], [], []
    offset = 0
    for name, o, u, v in walls:
        p, t = _rectangle(o, u, v, size)
        pts.append(p)
        tris.append(t + offset)
        names += [name] * len(t)
        offset += len(p)
    return np.vstack(pts), np.vstack(tris), names


def write_cell(scene: Scene, height_m: float, path: Path) -> Path:
    """Write the cell mesh as ASCII STL (metres) and return its path."""
    import meshio

    pts, tris, _ = cell_geometry(scene, height_m)
    path.parent.mkdir(parents=True, exist_ok=True)
    meshio.write(path, meshio.Mesh(pts, [("triangle", tris)]), file_format="stl", binary=False)
    return path
