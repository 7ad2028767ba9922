"""The kinematics behind a slide: rotations fitted to the spring changes of common contacts.

Each contact present in both rest states gives three equations: its tangential spring change
minus the tangential relative displacement of the two contact points, against the unknown
rotations of its beads (:mod:`taplab.analysis.yields` explains the method). The rotations are
fitted by iteratively reweighted sparse least squares; what a contact's spring change keeps
unexplained is its slip.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from taplab.analysis.contact_state import ContactState, pair_keys, wall_keys
from taplab.analysis.contacts import Material, reduced_radius
from taplab.workflow.errors import DataError


def cross_rows(n: np.ndarray) -> np.ndarray:
    """(m, 3, 3) matrices N with N @ a = a x n."""
    z = np.zeros(len(n))
    return np.stack([np.stack([z, n[:, 2], -n[:, 1]], 1),
                     np.stack([-n[:, 2], z, n[:, 0]], 1),
                     np.stack([n[:, 1], -n[:, 0], z], 1)], 1)


def periods(before: ContactState, after: ContactState) -> np.ndarray:
    """Period per axis (inf where not periodic) used to unwrap displacements and branches."""
    for st in (before, after):
        if st.period is not None:
            return np.asarray(st.period, float)
    box = before.box if before.box is not None else after.box
    if box is not None:
        return np.diff(np.asarray(box, float), axis=1)[:, 0]
    # without a box, a particle that crossed a periodic side moved by about the extent of the
    # pack; rest-state displacements are far below half of it, so rounding finds the crossing
    ext = np.ptp(before.position, axis=0) + 2 * np.mean(before.radius)
    return ext


def weighted_least_squares(a, rhs: np.ndarray, w: np.ndarray) -> np.ndarray:
    """argmin |W (a x - rhs)| through the sparse normal equations.

    A bead without contact has an empty column; the tiny ridge (1e-12 of the mean diagonal)
    gives it zero rotation, the minimum-norm answer, without touching determined rotations.
    An iterative solver (lsqr) needed thousands of iterations per reweighting here.
    """
    from scipy import sparse
    from scipy.sparse.linalg import spsolve

    aw = sparse.diags(w) @ a
    ata = (aw.T @ aw).tocsc()
    diag = ata.diagonal()
    ridge = 1e-12 * (float(diag.mean()) if diag.size and diag.mean() > 0 else 1.0)
    ata = ata + sparse.identity(ata.shape[0], format="csc") * ridge
    return np.asarray(spsolve(ata, aw.T @ (w * rhs)))


@dataclass
class Equations:
    """Kinematic equations of the contacts common to both states (pairs first, then walls).

    Each contact contributes three rows: its spring change minus the tangential relative
    displacement of its contact points (``rhs``), against the rotations of its beads.
    """

    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]]  # (bead rows, radii, normals)
    rhs: np.ndarray  # (m, 3) m
    normals: np.ndarray  # (m, 3)
    scale: np.ndarray  # (m,) spring length at the Coulomb limit, m
    beads: tuple[tuple[np.ndarray, np.ndarray], ...]  # the two beads of each row block

    @property
    def n(self) -> int:
        return len(self.rhs)


@dataclass
class Matched:
    """Which contacts of the state before are still there after the tap, pairs and walls."""

    ib: np.ndarray  # common pairs: rows in the state before / after
    ia: np.ndarray
    sb: np.ndarray  # +-1: the order each state lists a pair's ids in (pair_keys)
    sa: np.ndarray
    lost_p: np.ndarray
    created_p: np.ndarray
    wb: np.ndarray | None  # common wall contacts (None without walls in both states)
    wa: np.ndarray | None
    lost_w: np.ndarray
    created_w: np.ndarray


def match_contacts(before: ContactState, after: ContactState) -> Matched:
    """Pair and wall contacts matched between the two states by their keys."""
    kb, sb = pair_keys(before.pairs)
    ka, sa = pair_keys(after.pairs)
    _, ib, ia = np.intersect1d(kb, ka, assume_unique=False, return_indices=True)
    lost_p = np.ones(len(kb), bool)
    lost_p[ib] = False
    created_p = np.ones(len(ka), bool)
    created_p[ia] = False
    if before.walls is not None and after.walls is not None and before.n_walls \
            and after.n_walls:
        kwb, kwa = wall_keys(before.walls), wall_keys(after.walls)
        _, wb, wa = np.intersect1d(kwb, kwa, return_indices=True)
        lost_w = np.ones(len(kwb), bool)
        lost_w[wb] = False
        created_w = np.ones(len(kwa), bool)
        created_w[wa] = False
        return Matched(ib, ia, sb, sa, lost_p, created_p, wb, wa, lost_w, created_w)
    return Matched(ib, ia, sb, sa, lost_p, created_p, None, None,
                    np.ones(before.n_walls, bool), np.ones(after.n_walls, bool))


def contact_equations(before: ContactState, after: ContactState, material: Material,
               mt: Matched) -> Equations:
    """The kinematic equations of the common contacts (see the module docstring)."""
    period = periods(before, after)
    if not np.array_equal(before.particle_id, after.particle_id):
        raise DataError("the two rest states hold different particles")
    dx = after.position - before.position
    finite = np.isfinite(period) & (period > 0)
    dx[:, finite] -= period[finite] * np.rint(dx[:, finite] / period[finite])

    # --- pair contacts, in the canonical (smaller id first) order
    ib, ia, sb, sa = mt.ib, mt.ia, mt.sb, mt.sa
    ida = np.minimum(before.pairs["id_i"][ib], before.pairs["id_j"][ib]).astype(np.int64)
    idb = np.maximum(before.pairs["id_i"][ib], before.pairs["id_j"][ib]).astype(np.int64)
    pi, pj = before.index_of(ida), before.index_of(idb)
    branch = before.position[pj] - before.position[pi]
    branch[:, finite] -= period[finite] * np.rint(branch[:, finite] / period[finite])
    n = branch / np.linalg.norm(branch, axis=1)[:, None]
    hist_b = np.asarray(before.pairs["history"], float)[ib, :3] * sb[ib, None]
    hist_a = np.asarray(after.pairs["history"], float)[ia, :3] * sa[ia, None]
    rel = dx[pi] - dx[pj]
    rhs_p = (hist_a - hist_b) - (rel - np.sum(rel * n, 1)[:, None] * n)
    scale_p = spring_range(material, before.pairs, ib, before.radius[pi], before.radius[pj])

    # --- wall contacts: the wall is back where it was, the particle's point moves
    if mt.wb is not None:
        wb, wa = mt.wb, mt.wa
        pw = before.index_of(np.asarray(before.walls["id_particle"])[wb])
        nw = np.asarray(before.walls["pos_contact"], float)[wb] - before.position[pw]
        nw /= np.linalg.norm(nw, axis=1)[:, None]
        dxw = dx[pw]
        hw = (np.asarray(after.walls["history"], float)[wa, :3]
              - np.asarray(before.walls["history"], float)[wb, :3])
        rhs_w = hw - (dxw - np.sum(dxw * nw, 1)[:, None] * nw)
        rw = before.radius[pw]
        scale_w = spring_range(material, before.walls, wb, rw, None)
    else:
        pw = np.empty(0, np.int64)
        nw = np.empty((0, 3))
        rhs_w = np.empty((0, 3))
        rw = np.empty(0)
        scale_w = np.empty(0)
    return Equations(
        parts=[(pi, before.radius[pi], n), (pj, before.radius[pj], n), (pw, rw, nw)],
        rhs=np.concatenate([rhs_p, rhs_w]), normals=np.concatenate([n, nw]),
        scale=np.concatenate([scale_p, scale_w]), beads=((pi, pj), (pw, pw)))


def rotation_matrix(eq: Equations, n_part: int):
    """Sparse (3m, 3 n_part) matrix of the contact-point motion due to the bead rotations."""
    from scipy import sparse

    m_p = len(eq.parts[0][0])
    rows, cols, vals = [], [], []
    for c0, (part, rad, nn) in zip((0, 0, m_p), eq.parts, strict=True):
        if len(part) == 0:
            continue
        mat3 = cross_rows(nn) * rad[:, None, None]
        rr = c0 + np.arange(len(part))
        for r in range(3):
            for c in range(3):
                rows.append(3 * rr + r)
                cols.append(3 * part + c)
                vals.append(mat3[:, r, c])
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))),
                             shape=(3 * eq.n, 3 * n_part))


def fit_slips(eq: Equations, a, tolerance: float, iterations: int
               ) -> tuple[np.ndarray, np.ndarray, int]:
    """Rotations fitted by reweighted least squares; the slip of each contact.

    Returns the slip (in units of the spring length at the Coulomb limit), the fitted
    rotations (3 per bead) and the number of rounds.
    """
    # rows stay in metres: the noise of the kinematics (rounded positions, linearised
    # rotations) is absolute, and weighting by 1/range would let grazing contacts rule
    m = eq.n
    rhs = eq.rhs.ravel()
    weight = np.ones(m)
    slid_now = None
    done = 0
    for done in range(1, iterations + 1):  # noqa: B007 - the count is reported
        theta = weighted_least_squares(a, rhs, np.repeat(weight, 3))
        res = (rhs - a @ theta).reshape(m, 3)
        res -= np.sum(res * eq.normals, 1)[:, None] * eq.normals
        with np.errstate(invalid="ignore", divide="ignore"):
            slip = np.linalg.norm(res, axis=1) / eq.scale
        slip = np.where(np.isfinite(slip), slip, np.inf)
        flags = slip >= tolerance
        if slid_now is not None and np.array_equal(flags, slid_now):
            break
        slid_now = flags
        # Cauchy weights: a slid contact barely pulls on the rotations of its beads, yet a
        # bead whose every contact slid keeps a defined rotation (a hard cut would zero it)
        weight = 1.0 / (1.0 + (slip / tolerance) ** 2)
    return slip, theta, done


def uncertain_contacts(eq: Equations, theta: np.ndarray, radius: np.ndarray, tolerance: float
               ) -> tuple[np.ndarray, float]:
    """Contacts whose verdict the linearised rotations make uncertain; the largest rotation.

    The second order of a finite rotation, r theta^2 / 4 along the tangent plane, is what
    the linear fit cannot represent: beyond the slip threshold the verdict is uncertain.
    """
    rot = np.linalg.norm(theta.reshape(len(radius), 3), axis=1)
    worst = np.concatenate([np.maximum(radius[a_] * rot[a_] ** 2, radius[b_] * rot[b_] ** 2)
                            for a_, b_ in eq.beads]) / 4.0
    with np.errstate(invalid="ignore", divide="ignore"):
        uncertain = worst / eq.scale >= tolerance
    return uncertain, float(rot.max()) if len(rot) else 0.0



def spring_range(material: Material, cols, rows, r1, r2) -> np.ndarray:
    """mu |F_n| / k_t of the selected contacts: the spring length at the Coulomb limit, m."""
    r_eff = reduced_radius(r1, r2)
    overlap = np.asarray(cols["overlap"], float)[rows]
    _, kt = material.stiffness(overlap, r_eff)
    fn = np.linalg.norm(np.asarray(cols["force_normal"], float)[rows], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return material.friction * fn / kt

