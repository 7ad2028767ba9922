"""What the yield detector knows of one rest state: particles sorted by id, and its contacts.

Pair contacts are keyed by their two particle ids (in either order LIGGGHTS lists them),
wall contacts by particle, mesh and triangle, so that two rest states can be matched.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from taplab.workflow.errors import DataError

ID_BITS = 32


@dataclass
class ContactState:
    """What the yield detector needs from one rest state.

    Attributes
    ----------
    particle_id, position, radius
        Particles sorted by id; positions (n, 3) m, radii (n,) m.
    pairs
        Pair contact columns (``id_i, id_j, force_normal, history, overlap``; arrays as read by
        :func:`taplab.workflow.dumps.iter_local` or from ``run.h5``).
    walls
        Wall contact columns (``id_particle, id_mesh, id_triangle, pos_contact,
        force_normal, history, overlap``) or ``None``.
    box
        (3, 2) box bounds, used for particles that cross a periodic boundary; ``None`` to
        estimate the periods from the extent of the pack.
    period
        (3,) period of each axis, ``inf`` where not periodic; takes precedence over ``box``.
    """

    particle_id: np.ndarray
    position: np.ndarray
    radius: np.ndarray
    pairs: Mapping[str, np.ndarray]
    walls: Mapping[str, np.ndarray] | None = None
    box: np.ndarray | None = None
    period: np.ndarray | None = None

    def __post_init__(self):
        order = np.argsort(np.asarray(self.particle_id, np.int64), kind="stable")
        self.particle_id = np.asarray(self.particle_id, np.int64)[order]
        self.position = np.asarray(self.position, float)[order]
        self.radius = np.asarray(self.radius, float)[order]
        if self.position.shape != (len(self.particle_id), 3):
            raise DataError(f"particles: position shape {self.position.shape} for "
                            f"{len(self.particle_id)} ids")

    @property
    def n_pairs(self) -> int:
        return len(self.pairs["id_i"])

    @property
    def n_walls(self) -> int:
        return 0 if self.walls is None else len(self.walls["id_particle"])

    def index_of(self, ids: np.ndarray) -> np.ndarray:
        """Row of each particle id in the sorted particle table."""
        ids = np.asarray(ids, np.int64)
        k = np.searchsorted(self.particle_id, ids)
        k = np.clip(k, 0, len(self.particle_id) - 1)
        if len(ids) and not np.array_equal(self.particle_id[k], ids):
            missing = ids[self.particle_id[k] != ids][:5]
            raise DataError(f"contacts name particles {missing.tolist()} absent from the "
                            "particle table")
        return k


def pair_keys(pairs: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """An int64 key per pair contact independent of the order of its two ids, and +-1.

    The sign is -1 where the dump lists the pair as (larger id, smaller id): its spring and
    forces then refer to the other particle and are negated to compare states.
    """
    i = np.asarray(pairs["id_i"], np.int64)
    j = np.asarray(pairs["id_j"], np.int64)
    if len(i) and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= 1 << ID_BITS - 1):
        raise DataError("particle ids outside 0..2^31")
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    return (lo << ID_BITS) | hi, np.where(i <= j, 1.0, -1.0)


def wall_keys(walls: Mapping[str, np.ndarray]) -> np.ndarray:
    """An int64 key per wall contact from (mesh, triangle, particle).

    LIGGGHTS keeps one spring per particle and triangle, so a bead that rolls onto the next
    triangle has a new contact; the key follows that. Bits: mesh 8, triangle 24, particle 31.
    """
    mesh = np.asarray(walls["id_mesh"], np.int64)
    tri = np.asarray(walls["id_triangle"], np.int64)
    part = np.asarray(walls["id_particle"], np.int64)
    if len(mesh) and (mesh.max() >= 1 << 8 or tri.max() >= 1 << 24 or part.max() >= 1 << 31
                      or min(mesh.min(), tri.min(), part.min()) < 0):
        raise DataError("wall contact ids outside mesh < 256, triangle < 2^24, particle < 2^31")
    return (mesh << 55) | (tri << 31) | part


