"""Yield events between two rest states: contacts lost, created and slid by a tap.

Between the rest state before a tap and the one after it, every contact of the first state is
either *lost* (gone after the tap), *slid* (still there, but its tangential spring changed by
more than the relative motion of the two surfaces can explain elastically) or kept; contacts
of the second state that were not in the first are *created*. The yield fraction of the tap is
``(lost + created + slid) / n_before``.

How a slide is told from an elastic change
------------------------------------------
LIGGGHTS' tangential spring (``history``) integrates the relative tangential velocity of the
two contact points and is truncated at the Coulomb limit. Without a slide, its change between
two rest states equals the relative tangential displacement of the contact points,
``P_t (dx_i - dx_j) + (r_i dtheta_i + r_j dtheta_j) x n`` (n from i to j, P_t the projector
on the tangent plane); a slide removes the excess. Translations dx come from the particle
positions. Rotations dtheta are not in a dump, so they are fitted: 3 unknowns per particle
against 2 equations per contact (about 6 contacts per particle), by sparse least squares,
repeated with the contacts that slid down-weighted until the set of slid contacts stops
changing. The *slip* of a
contact is the part of its spring change that the fitted motion does not explain.

A contact slid when its slip exceeds ``tolerance * mu |F_n| / k_t``: the fraction
``tolerance`` of the spring's whole elastic range (the spring length at the Coulomb limit),
so the test is the same on stiff and soft, loaded and light contacts. On an elastic load and
unload of a settled pack the slip of every contact stays below 4e-5 of that range (the
linearised rotations and the 12 digits of the dump), so the default 1e-2 leaves a margin of
~250 while still counting a slide that moves the tangential force by 1 % of its bound.
Positions must be written with >= 11 significant digits for this (LIGGGHTS' default ``%g``
gives 6, i.e. 0.1 nm on a 1 mm box: the size of the whole spring of a 45 um bead).

Validity: the rotations are linearised. A finite rotation theta moves a contact point by an
extra ~ r theta^2 / 4 in the tangent plane, which the fit cannot represent; contacts where
that exceeds the slip threshold are counted in ``n_uncertain`` (their verdict may be a false
slide). For 45 um beads at E = 1e8 Pa the threshold is ~1e-12 m, so the classification is
clean while beads turn by less than ~4e-4 rad (rolling by < ~10 nm) between the two states,
as in gentle taps; after a strong tap the slid count is an upper bound.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from taplab.analysis.contacts import Material
from taplab.workflow.errors import DataError, InputError

#: Slip, in units of the spring length at the Coulomb limit mu |F_n| / k_t, above which a
#: contact slid (see the module docstring for the measured noise floor).
SLIP_TOLERANCE = 1e-2

_ID_BITS = 32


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
    if len(i) and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= 1 << _ID_BITS - 1):
        raise DataError("particle ids outside 0..2^31")
    lo, hi = np.minimum(i, j), np.maximum(i, j)
    return (lo << _ID_BITS) | hi, np.where(i <= j, 1.0, -1.0)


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


@dataclass
class YieldEvents:
    """Contacts lost, created and slid between two rest states (pairs, then walls).

    Masks are aligned with the contacts of the state they refer to: ``lost`` and ``slid_before``
    with the state before (pairs first, then walls), ``created`` and ``slid`` with the state
    after. ``slip`` is in units of the spring length at the Coulomb limit (NaN when lost).
    """

    n_before: int
    n_after: int
    n_pairs_before: int
    n_pairs_after: int
    lost: np.ndarray
    created: np.ndarray
    slid_before: np.ndarray
    slid: np.ndarray
    slip: np.ndarray
    tolerance: float
    n_fit_iterations: int
    n_uncertain: int = 0
    max_rotation: float = 0.0

    @property
    def yielded_before(self) -> np.ndarray:
        """Contacts of the state before that yielded (lost or slid)."""
        return self.lost | self.slid_before

    @property
    def renewed_after(self) -> np.ndarray:
        """Contacts of the state after that were renewed by the tap (created or slid)."""
        return self.created | self.slid

    @property
    def yield_fraction(self) -> float:
        """(lost + created + slid) / contacts present before the tap."""
        if self.n_before == 0:
            return float("nan")
        return float(self.lost.sum() + self.created.sum() + self.slid_before.sum()) / self.n_before

    @property
    def yielded_fraction(self) -> float:
        """(lost + slid) / contacts before: the fraction of the old contacts that yielded.

        This is the model's F = int P omega_y (each old contact counted once); the yield
        fraction above also counts the contacts a tap created, and can exceed 1.
        """
        if self.n_before == 0:
            return float("nan")
        return float(self.yielded_before.sum()) / self.n_before

    def summary(self) -> dict[str, float]:
        """Counts, fractions and fit diagnostics as plain numbers (for JSON and HDF5 attrs)."""
        return {
            "n_before": self.n_before, "n_after": self.n_after,
            "lost": int(self.lost.sum()), "created": int(self.created.sum()),
            "slid": int(self.slid_before.sum()),
            "slid_pairs": int(self.slid_before[:self.n_pairs_before].sum()),
            "slid_walls": int(self.slid_before[self.n_pairs_before:].sum()),
            "yield_fraction": self.yield_fraction,
            "yielded_fraction": self.yielded_fraction,
            "slip_tolerance": self.tolerance,
            "n_uncertain": self.n_uncertain,
            "max_rotation_rad": self.max_rotation,
            "max_slip_kept": float(np.nanmax(np.where(self.slid_before | self.lost, np.nan,
                                                      self.slip), initial=0.0)),
        }


def _cross_rows(n: np.ndarray) -> np.ndarray:
    """(m, 3, 3) matrices N with N @ a = a x n."""
    z = np.zeros(len(n))
    return np.stack([np.stack([z, n[:, 2], -n[:, 1]], 1),
                     np.stack([-n[:, 2], z, n[:, 0]], 1),
                     np.stack([n[:, 1], -n[:, 0], z], 1)], 1)


def _periods(before: ContactState, after: ContactState) -> np.ndarray:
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


def _weighted_least_squares(a, rhs: np.ndarray, w: np.ndarray) -> np.ndarray:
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
class _Equations:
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
class _Matched:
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


def _match(before: ContactState, after: ContactState) -> _Matched:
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
        return _Matched(ib, ia, sb, sa, lost_p, created_p, wb, wa, lost_w, created_w)
    return _Matched(ib, ia, sb, sa, lost_p, created_p, None, None,
                    np.ones(before.n_walls, bool), np.ones(after.n_walls, bool))


def _equations(before: ContactState, after: ContactState, material: Material,
               mt: _Matched) -> _Equations:
    """The kinematic equations of the common contacts (see the module docstring)."""
    period = _periods(before, after)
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
    scale_p = _spring_range(material, before.pairs, ib, before.radius[pi], before.radius[pj])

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
        scale_w = _spring_range(material, before.walls, wb, rw, None)
    else:
        pw = np.empty(0, np.int64)
        nw = np.empty((0, 3))
        rhs_w = np.empty((0, 3))
        rw = np.empty(0)
        scale_w = np.empty(0)
    return _Equations(
        parts=[(pi, before.radius[pi], n), (pj, before.radius[pj], n), (pw, rw, nw)],
        rhs=np.concatenate([rhs_p, rhs_w]), normals=np.concatenate([n, nw]),
        scale=np.concatenate([scale_p, scale_w]), beads=((pi, pj), (pw, pw)))


def _rotation_matrix(eq: _Equations, n_part: int):
    """Sparse (3m, 3 n_part) matrix of the contact-point motion due to the bead rotations."""
    from scipy import sparse

    m_p = len(eq.parts[0][0])
    rows, cols, vals = [], [], []
    for c0, (part, rad, nn) in zip((0, 0, m_p), eq.parts, strict=True):
        if len(part) == 0:
            continue
        mat3 = _cross_rows(nn) * rad[:, None, None]
        rr = c0 + np.arange(len(part))
        for r in range(3):
            for c in range(3):
                rows.append(3 * rr + r)
                cols.append(3 * part + c)
                vals.append(mat3[:, r, c])
    return sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))),
                             shape=(3 * eq.n, 3 * n_part))


def _fit_slips(eq: _Equations, a, tolerance: float, iterations: int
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
        theta = _weighted_least_squares(a, rhs, np.repeat(weight, 3))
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


def _uncertain(eq: _Equations, theta: np.ndarray, radius: np.ndarray, tolerance: float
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


def detect_yields(before: ContactState, after: ContactState, material: Material,
                  tolerance: float = SLIP_TOLERANCE, iterations: int = 12) -> YieldEvents:
    """Classify the contacts of two rest states into lost, created, slid and kept.

    The steps: match the contacts of the two states by key, write the kinematic equation of
    each common contact, fit the bead rotations, and call slid the contacts whose spring
    change the fitted motion leaves unexplained by more than ``tolerance`` (module
    docstring).

    Parameters
    ----------
    before, after
        The rest states before and after the tap.
    material
        Bead material (for k_t and mu).
    tolerance
        Slip threshold in units of the spring length at the Coulomb limit.
    iterations
        Most rounds of the rotation fit; each down-weights the contacts that the previous
        one found sliding (iteratively reweighted least squares, Cauchy weights).
    """
    if not tolerance > 0:
        raise InputError("tolerance", tolerance, "> 0")
    mt = _match(before, after)
    eq = _equations(before, after, material, mt)
    if eq.n:
        a = _rotation_matrix(eq, len(before.particle_id))
        slip, theta, done = _fit_slips(eq, a, tolerance, iterations)
        uncertain, max_rotation = _uncertain(eq, theta, before.radius, tolerance)
    else:
        slip, done = np.zeros(0), 0
        uncertain, max_rotation = np.zeros(0, bool), 0.0
    return _assemble(before, after, mt, slip, tolerance, done, uncertain, max_rotation)


def _assemble(before: ContactState, after: ContactState, mt: _Matched, slip: np.ndarray,
              tolerance: float, done: int, uncertain: np.ndarray,
              max_rotation: float) -> YieldEvents:
    """The per-state masks of the events from the slips of the common contacts."""
    slid_flag = slip >= tolerance
    npb, npa = len(mt.lost_p), len(mt.created_p)
    m_p = len(mt.ib)
    nb_tot, na_tot = npb + before.n_walls, npa + after.n_walls
    slid_before = np.zeros(nb_tot, bool)
    slid_after = np.zeros(na_tot, bool)
    slip_before = np.full(nb_tot, np.nan)
    slid_before[mt.ib] = slid_flag[:m_p]
    slid_after[mt.ia] = slid_flag[:m_p]
    slip_before[mt.ib] = slip[:m_p]
    if mt.wb is not None and len(mt.wb):
        slid_before[npb + mt.wb] = slid_flag[m_p:]
        slid_after[npa + mt.wa] = slid_flag[m_p:]
        slip_before[npb + mt.wb] = slip[m_p:]
    return YieldEvents(
        n_before=nb_tot, n_after=na_tot, n_pairs_before=npb, n_pairs_after=npa,
        lost=np.concatenate([mt.lost_p, mt.lost_w]),
        created=np.concatenate([mt.created_p, mt.created_w]),
        slid_before=slid_before, slid=slid_after, slip=slip_before, tolerance=tolerance,
        n_fit_iterations=done, n_uncertain=int(uncertain.sum()), max_rotation=max_rotation)


def _spring_range(material: Material, cols, rows, r1, r2) -> np.ndarray:
    """mu |F_n| / k_t of the selected contacts: the spring length at the Coulomb limit, m."""
    r_eff = r1 if r2 is None else r1 * r2 / (r1 + r2)
    overlap = np.asarray(cols["overlap"], float)[rows]
    _, kt = material.stiffness(overlap, r_eff)
    fn = np.linalg.norm(np.asarray(cols["force_normal"], float)[rows], axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return material.friction * fn / kt
