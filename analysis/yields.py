"""Yield events between two rest states, and the contact model's inputs measured on them.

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

#: The fitted dsigma / <sigma_n> is kept within exp(+-LN_DS_BOUND).
LN_DS_BOUND = 12.0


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


def from_h5(group, period: np.ndarray | None = None) -> ContactState:
    """Build a :class:`ContactState` from a ``/states/TTTTTT`` group of ``run.h5``."""
    def cols(name):
        if name not in group:
            return None
        return {k: np.asarray(v[()]) for k, v in group[name].items()}

    p = cols("particles")
    if p is None or not {"id", "position", "radius"} <= set(p):
        raise DataError(f"{group.file.filename}: {group.name}/particles lacks id, position or "
                        "radius")
    pairs = cols("pairs")
    if pairs is None:
        raise DataError(f"{group.file.filename}: {group.name} has no pairs group")
    box = None
    for where in (group.attrs, group["particles"].attrs, group.file.attrs):
        if "box" in where:
            b = np.asarray(where["box"], float)
            box = b if b.shape == (3, 2) else b.T if b.shape == (2, 3) else None
            if box is not None:
                break
    return ContactState(p["id"], p["position"], p["radius"], pairs, cols("walls"), box, period)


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


def detect_yields(before: ContactState, after: ContactState, material: Material,
                  tolerance: float = SLIP_TOLERANCE, iterations: int = 12) -> YieldEvents:
    """Classify the contacts of two rest states into lost, created, slid and kept.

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
    from scipy import sparse

    kb, sb = pair_keys(before.pairs)
    ka, sa = pair_keys(after.pairs)
    _, ib, ia = np.intersect1d(kb, ka, assume_unique=False, return_indices=True)
    npb, npa = len(kb), len(ka)
    lost_p = np.ones(npb, bool)
    lost_p[ib] = False
    created_p = np.ones(npa, bool)
    created_p[ia] = False

    period = _periods(before, after)
    if not np.array_equal(before.particle_id, after.particle_id):
        raise DataError("the two rest states hold different particles")
    dx = after.position - before.position
    finite = np.isfinite(period) & (period > 0)
    dx[:, finite] -= period[finite] * np.rint(dx[:, finite] / period[finite])

    # --- equations of the common pair contacts, in the canonical (smaller id first) order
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
    blocks = [(pi, before.radius[pi], n), (pj, before.radius[pj], n)]

    # --- wall contacts: the wall is back where it was, the particle's point moves
    wb = wa = None
    if before.walls is not None and after.walls is not None and before.n_walls \
            and after.n_walls:
        kwb, kwa = wall_keys(before.walls), wall_keys(after.walls)
        _, wb, wa = np.intersect1d(kwb, kwa, return_indices=True)
        lost_w = np.ones(len(kwb), bool)
        lost_w[wb] = False
        created_w = np.ones(len(kwa), bool)
        created_w[wa] = False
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
        lost_w = np.ones(before.n_walls, bool)
        created_w = np.ones(after.n_walls, bool)
        pw = np.empty(0, np.int64)
        nw = np.empty((0, 3))
        rhs_w = np.empty((0, 3))
        rw = np.empty(0)
        scale_w = np.empty(0)

    m_p, m_w = len(ib), len(pw)
    n_part = len(before.particle_id)
    rows, cols, vals = [], [], []
    for c0, (part, rad, nn) in ((0, blocks[0]), (0, blocks[1]), (m_p, (pw, rw, nw))):
        if len(part) == 0:
            continue
        mat3 = _cross_rows(nn) * rad[:, None, None]
        eq = c0 + np.arange(len(part))
        for r in range(3):
            for c in range(3):
                rows.append(3 * eq + r)
                cols.append(3 * part + c)
                vals.append(mat3[:, r, c])
    m = m_p + m_w
    rhs = np.concatenate([rhs_p, rhs_w]).ravel()
    normals = np.concatenate([n, nw])
    scale = np.concatenate([scale_p, scale_w])
    if m:
        a = sparse.csr_matrix((np.concatenate(vals), (np.concatenate(rows),
                                                     np.concatenate(cols))),
                              shape=(3 * m, 3 * n_part))
        # rows stay in metres: the noise of the kinematics (rounded positions, linearised
        # rotations) is absolute, and weighting by 1/range would let grazing contacts rule
        weight = np.ones(m)
        slid_now = None
        done = 0
        for done in range(1, iterations + 1):  # noqa: B007 - the count is reported
            theta = _weighted_least_squares(a, rhs, np.repeat(weight, 3))
            res = (rhs - a @ theta).reshape(m, 3)
            res -= np.sum(res * normals, 1)[:, None] * normals
            with np.errstate(invalid="ignore", divide="ignore"):
                slip = np.linalg.norm(res, axis=1) / scale
            slip = np.where(np.isfinite(slip), slip, np.inf)
            flags = slip >= tolerance
            if slid_now is not None and np.array_equal(flags, slid_now):
                break
            slid_now = flags
            # Cauchy weights: a slid contact barely pulls on the rotations of its beads, yet a
            # bead whose every contact slid keeps a defined rotation (a hard cut would zero it)
            weight = 1.0 / (1.0 + (slip / tolerance) ** 2)
        # second order of a finite rotation, r theta^2 / 4 along the tangent plane, that the
        # linear fit cannot represent: beyond the slip threshold the verdict is uncertain
        rot = np.linalg.norm(theta.reshape(n_part, 3), axis=1)
        r_all = before.radius
        parts_of = [(pi, pj), (pw, pw)]
        worst = np.concatenate([np.maximum(r_all[a_] * rot[a_] ** 2, r_all[b_] * rot[b_] ** 2)
                                for a_, b_ in parts_of]) / 4.0
        with np.errstate(invalid="ignore", divide="ignore"):
            uncertain = worst / scale >= tolerance
        max_rotation = float(rot.max()) if len(rot) else 0.0
    else:
        slip = np.zeros(0)
        done = 0
        uncertain = np.zeros(0, bool)
        max_rotation = 0.0
    slid_flag = slip >= tolerance

    # --- assemble per state
    nb_tot, na_tot = npb + before.n_walls, npa + after.n_walls
    slid_before = np.zeros(nb_tot, bool)
    slid_after = np.zeros(na_tot, bool)
    slip_before = np.full(nb_tot, np.nan)
    slid_before[ib] = slid_flag[:m_p]
    slid_after[ia] = slid_flag[:m_p]
    slip_before[ib] = slip[:m_p]
    if m_w:
        slid_before[npb + wb] = slid_flag[m_p:]
        slid_after[npa + wa] = slid_flag[m_p:]
        slip_before[npb + wb] = slip[m_p:]
    return YieldEvents(
        n_before=nb_tot, n_after=na_tot, n_pairs_before=npb, n_pairs_after=npa,
        lost=np.concatenate([lost_p, lost_w]), created=np.concatenate([created_p, created_w]),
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


# --------------------------------------------------------------------------- model inputs


def binomial_interval(k: np.ndarray, n: np.ndarray, confidence: float = 0.95
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Clopper-Pearson (exact) interval of a binomial proportion k/n.

    Exact rather than Wilson because the deep bins have k = 0 of a few contacts, where the
    interval's upper end is the information.
    """
    from scipy.stats import beta

    k = np.asarray(k, float)
    n = np.asarray(n, float)
    a = (1.0 - confidence) / 2.0
    with np.errstate(invalid="ignore"):
        lo = np.where(k > 0, beta.ppf(a, k, n - k + 1), 0.0)
        hi = np.where(k < n, beta.ppf(1 - a, k + 1, n - k), 1.0)
    lo = np.where(n > 0, lo, np.nan)
    hi = np.where(n > 0, hi, np.nan)
    return lo, hi


@dataclass
class OmegaY:
    """Measured yield probability per trap-depth bin (depth in units of <sigma_n>).

    ``dsigma`` and ``amplitude`` fit omega_y = A exp(-depth/dsigma) with A <= 1 free;
    ``dsigma_paper`` fits the paper's form with A = 1.
    """

    edges: np.ndarray
    n: np.ndarray
    k: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    dsigma: float
    dsigma_stderr: float
    amplitude: float
    dsigma_paper: float = float("nan")

    @property
    def fraction(self) -> np.ndarray:
        with np.errstate(invalid="ignore", divide="ignore"):
            return self.k / self.n

    @property
    def centres(self) -> np.ndarray:
        return 0.5 * (self.edges[1:] + self.edges[:-1])


def omega_y(depth: np.ndarray, yielded: np.ndarray, edges: np.ndarray | None = None,
            confidence: float = 0.95) -> OmegaY:
    """Fraction of contacts that yielded per trap-depth bin, and the model's fit.

    The model says omega_y = A exp(-depth / dsigma), with A = 1 in the paper; both are fitted
    by maximum binomial likelihood on the contacts themselves (not on the bins), so the bins
    only serve the plot.

    Parameters
    ----------
    depth
        Trap depth of each contact before the tap, (mu sigma_n - sigma_t) / <sigma_n>.
    yielded
        Whether it yielded (lost or slid) in the tap.
    edges
        Depth bin edges; default 12 bins of equal counts.
    """
    from scipy.optimize import minimize, minimize_scalar

    depth = np.asarray(depth, float)
    yielded = np.asarray(yielded, bool)
    ok = np.isfinite(depth)
    depth, yielded = np.clip(depth[ok], 0.0, None), yielded[ok]
    if edges is None:
        edges = np.unique(np.quantile(depth, np.linspace(0, 1, 13))) if len(depth) else \
            np.array([0.0, 1.0])
        edges[-1] = np.nextafter(edges[-1], np.inf)
    edges = np.asarray(edges, float)
    which = np.digitize(depth, edges) - 1
    inside = (which >= 0) & (which < len(edges) - 1)
    n = np.bincount(which[inside], minlength=len(edges) - 1).astype(float)
    k = np.bincount(which[inside], weights=yielded[inside].astype(float),
                    minlength=len(edges) - 1)
    lo, hi = binomial_interval(k, n, confidence)

    def nll(par):
        ln_a, ln_ds = par
        p = np.clip(np.exp(min(ln_a, 0.0) - depth / np.exp(ln_ds)), 1e-300, 1 - 1e-12)
        return -np.sum(np.where(yielded, np.log(p), np.log1p(-p)))

    ds, ds_err, amp = float("nan"), float("nan"), float("nan")
    ds1 = float("nan")
    if yielded.any() and (~yielded).any():
        # A <= 1 (a probability); ln dsigma is kept within e^{+-LN_DS_BOUND} of <sigma_n>, far
        # beyond any resolvable value, so a tap that yields everything gives a finite bound
        best = None
        for start in (-3.0, -1.0, 1.0):
            r = minimize(nll, x0=[np.log(max(yielded.mean(), 1e-6)), start], method="L-BFGS-B",
                         bounds=[(-50.0, 0.0), (-LN_DS_BOUND, LN_DS_BOUND)])
            if best is None or r.fun < best.fun:
                best = r
        ln_a, ln_ds = best.x
        amp, ds = float(np.exp(ln_a)), float(np.exp(ln_ds))
        ds_err = _stderr_ln_ds(nll, best.x) * ds
        r1 = minimize_scalar(lambda x: nll((0.0, x)), bounds=(-LN_DS_BOUND, LN_DS_BOUND),
                             method="bounded")
        ds1 = float(np.exp(r1.x))
    return OmegaY(edges, n, k, lo, hi, ds, ds_err, amp, ds1)


def _stderr_ln_ds(nll, x) -> float:
    """Standard error of ln dsigma from the numerical Hessian of the likelihood."""
    from taplab.analysis.numerics import hessian

    hess = hessian(nll, x)
    try:
        cov = np.linalg.inv(hess)
    except np.linalg.LinAlgError:
        return float("nan")
    return float(np.sqrt(cov[1, 1])) if cov[1, 1] > 0 else float("nan")


def p_rej(fn: np.ndarray, ft: np.ndarray, mean_fn: float, friction: float,
          n_bins: int = 20) -> dict[str, np.ndarray]:
    """Joint density of (sigma_n, sigma_t) / <sigma_n> of freshly renewed contacts.

    Returns the edges, the 2-D density and the marginal densities, with the ratio
    sigma_t / (mu sigma_n) whose uniformity on [0, 1] the paper assumes (Radjai et al.).
    """
    sn = np.asarray(fn, float) / mean_fn
    st = np.asarray(ft, float) / mean_fn
    en = np.linspace(0, 4, n_bins + 1)
    et = np.linspace(0, 4 * friction, n_bins + 1)
    h, _, _ = np.histogram2d(sn, st, bins=(en, et))
    tot = max(len(sn), 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = np.where(sn > 0, st / (friction * sn), np.nan)
    rh, re = np.histogram(ratio[np.isfinite(ratio)], bins=np.linspace(0, 1.0 + 1e-3, 11))
    return {
        "edges_n": en, "edges_t": et,
        "density": h / (tot * np.outer(np.diff(en), np.diff(et))),
        "density_n": np.histogram(sn, en)[0] / (tot * np.diff(en)),
        "ratio_edges": re, "ratio_density": rh / (tot * np.diff(re)),
        "ratio": ratio, "n": np.array(len(sn)),
    }
