"""The effective radius R* = r_i r_j / (r_i + r_j) of each contact, from what a dump holds.

The tangential stiffness k_t = 8 G* sqrt(R* delta) needs R*, which a contact dump does not
hold as such. In order of preference, each contact's R* comes from:

``atoms``
    Radii of a ``dump custom`` snapshot at the same time step, by particle id.
``contactArea``
    LIGGGHTS writes the area of the lens where the spheres intersect,
    A = pi/4 (S^2 - r^2)(r^2 - D^2) / r^2 with r = |x_j - x_i|, S = r_i + r_j = r + delta and
    D = r_i - r_j (``compute_pair_gran_local.cpp``). With q = S^2 - r^2 = delta (2 r + delta),
    R* = (S^2 - D^2) / (4 S) = (q + 4 A r^2 / (pi q)) / (4 S): exact, no cancellation.
``contactPoint``
    LIGGGHTS writes c = (x_i r_j + x_j r_i) / (r_i + r_j), so r_i = S |c - x_i| / r: exact.
``network``
    Every contact gives r_i + r_j = |x_j - x_i| + delta. Over the contact network these are
    more equations than radii, solved by least squares; the radii of a connected cluster are
    determined when it holds a cycle of odd length (a triangle) or a particle whose radius a
    wall contact gives (r = |contact point - centre| + delta). Exact to the dump's rounding.
``estimate``
    R* ~ (r_i + r_j) / 4, exact for equal radii and otherwise *high* by
    (r_i - r_j)^2 / (4 r_i r_j) (5.6 % at a radius ratio of 1.6), so k_t is high by half of
    that. Used only for contacts that nothing else determines (isolated pairs, chains);
    :class:`PairRadii` reports how many and how far off they can be.

For a wall contact R* = r of the particle: from ``atoms``, from ``contactArea``
(A = pi (r^2 - d^2) with r - d = delta, so r = (A / (pi delta) + delta) / 2), or from ``pos``
(r = |contact point - centre| + delta).

Lengths are in the dump's units (m in SI runs).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from taplab.analysis.contacts import reduced_radius
from taplab.workflow.errors import DataError

#: Where an R* came from (``pos``: a wall contact's |contact point - centre| + delta).
SOURCES = ("atoms", "contactArea", "contactPoint", "network", "pos", "estimate")

#: r_i + r_j spread (relative) above which a pack counts as having several sizes: the
#: default %g of LIGGGHTS rounds positions to ~1e-5 of a radius sum, far below this.
DISTINCT_SUMS = 1e-3

#: Largest relative misfit of r_i + r_j = S in a cluster whose radii the network solve takes.
NETWORK_TOLERANCE = 1e-3


def branch_vectors(pos_i: np.ndarray, pos_j: np.ndarray, box: np.ndarray | None = None,
                   periodic: np.ndarray | None = None, triclinic: bool = False) -> np.ndarray:
    """x_j - x_i of each contact, as the minimum image on the periodic axes of ``box``.

    LIGGGHTS remaps both positions into the box, so a contact across a periodic boundary is
    a box length apart in the dump.
    """
    d = np.asarray(pos_j, float) - np.asarray(pos_i, float)
    if box is None:
        return d
    length = np.diff(np.asarray(box, float), axis=1)[:, 0]
    on = np.isfinite(length) & (length > 0)
    if periodic is not None:
        on &= np.asarray(periodic, bool)
    if triclinic and on.any():
        far = np.abs(d[:, on]) > 0.25 * length[on]
        if far.any():
            raise DataError("contacts across the periodic boundary of a triclinic box: give "
                            "--atoms (the minimum image of a tilted box is not supported)")
        return d
    if on.any():
        d[:, on] -= length[on] * np.rint(d[:, on] / length[on])
    return d


@dataclass
class PairRadii:
    """R* of each pair contact and where it came from.

    Attributes
    ----------
    r_eff
        R* per contact.
    source
        Index into :data:`SOURCES` per contact.
    sums
        r_i + r_j per contact (from radii, or |x_j - x_i| + delta), NaN when unknown.
    bound
        Largest relative overestimate of R* among the ``estimate`` contacts (0 if none).
    radii
        Particle id -> radius, for the particles whose radius is known (from the network
        solve, contactPoint or atoms), to reuse for the walls.
    """

    r_eff: np.ndarray
    source: np.ndarray
    sums: np.ndarray
    bound: float = 0.0
    radii: dict[int, float] = field(default_factory=dict)

    def counts(self) -> dict[str, int]:
        """Number of contacts per source."""
        n = np.bincount(self.source, minlength=len(SOURCES))
        return {s: int(k) for s, k in zip(SOURCES, n, strict=True) if k}

    @property
    def main_source(self) -> str:
        """The source of most contacts (``"none"`` without contacts)."""
        if not len(self.source):
            return "none"
        return SOURCES[int(np.argmax(np.bincount(self.source, minlength=len(SOURCES))))]

    @property
    def n_estimated(self) -> int:
        return int(np.sum(self.source == SOURCES.index("estimate")))

    def several_sizes(self) -> bool:
        """True when the radius sums differ by more than rounding: several bead sizes."""
        s = self.sums[np.isfinite(self.sums)]
        return bool(len(s)) and (s.max() - s.min()) > DISTINCT_SUMS * s.mean()


def area_r_eff(dist: np.ndarray, overlap: np.ndarray, area: np.ndarray) -> np.ndarray:
    """Exact R* from the centre distance, the overlap and LIGGGHTS' ``contactArea``.

    Parameters
    ----------
    dist
        |x_j - x_i| (minimum image), m.
    overlap
        delta, m.
    area
        ``contactArea``, m^2.

    Returns
    -------
    numpy.ndarray
        R* per contact, m; NaN where delta or the area is not positive.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        q = overlap * (2.0 * dist + overlap)
        r_eff = (q + 4.0 * area * dist ** 2 / (np.pi * q)) / (4.0 * (dist + overlap))
    return np.where((overlap > 0) & (area > 0) & np.isfinite(r_eff), r_eff, np.nan)


def point_radii(pos_i: np.ndarray, branch: np.ndarray, overlap: np.ndarray,
                contact_point: np.ndarray, box=None, periodic=None, triclinic=False
                ) -> tuple[np.ndarray, np.ndarray]:
    """Exact (r_i, r_j) from LIGGGHTS' ``contactPoint`` c = (x_i r_j + x_j r_i) / (r_i + r_j).

    Parameters
    ----------
    pos_i
        Centres of the first particles, (n, 3).
    branch
        x_j - x_i as the minimum image (:func:`branch_vectors`), (n, 3).
    overlap
        delta, (n,).
    contact_point
        ``contactPoint``, (n, 3); LIGGGHTS computes it from the unwrapped ghost position.
    box, periodic, triclinic
        As for :func:`branch_vectors`, for c - x_i.

    Returns
    -------
    r_i, r_j
        Radii per contact; NaN where they come out non-positive.
    """
    dist = np.linalg.norm(branch, axis=1)
    toc = branch_vectors(pos_i, contact_point, box, periodic, triclinic)
    with np.errstate(divide="ignore", invalid="ignore"):
        ri = (dist + overlap) * np.linalg.norm(toc, axis=1) / dist
    rj = dist + overlap - ri
    ok = np.isfinite(ri) & (ri > 0) & (rj > 0)
    return np.where(ok, ri, np.nan), np.where(ok, rj, np.nan)


def network_radii(id_i: np.ndarray, id_j: np.ndarray, sums: np.ndarray,
                  known: Mapping[int, float] | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Particle radii from r_i + r_j = S over the contact network (least squares).

    Parameters
    ----------
    id_i, id_j
        Particle ids of the contacts.
    sums
        r_i + r_j of each contact.
    known
        Particle id -> radius known otherwise (a wall contact), added as equations.

    Returns
    -------
    ids, radii, determined
        Sorted ids of the particles in the network, their radii, and whether each is
        determined (its cluster has an odd cycle or a known radius, and fits its equations to
        :data:`NETWORK_TOLERANCE`); undetermined radii are NaN.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    from scipy.sparse.linalg import splu

    known = dict(known or {})
    ids, inv = np.unique(np.concatenate([id_i, id_j, np.fromiter(known, np.int64,
                                                                  len(known))]),
                         return_inverse=True)
    n, m = len(ids), len(id_i)
    a, b = inv[:m], inv[m:2 * m]
    kidx = inv[2 * m:]
    kval = np.fromiter(known.values(), float, len(known))
    if n == 0:
        return ids, np.empty(0), np.empty(0, bool)
    # a cluster is bipartite (one radius free) iff its double cover splits it in two
    cover = sp.coo_matrix((np.ones(2 * m), (np.concatenate([a, a + n]),
                                            np.concatenate([b + n, b]))), shape=(2 * n, 2 * n))
    _, half = connected_components(cover, directed=False)
    odd = half[:n] == half[n:]
    graph = sp.coo_matrix((np.ones(m), (a, b)), shape=(n, n))
    n_comp, comp = connected_components(graph, directed=False)
    good = np.zeros(n_comp, bool)
    np.logical_or.at(good, comp, odd)
    good[comp[kidx]] = True
    scale = float(np.nanmean(sums)) if m else float(np.mean(kval))
    rows = np.concatenate([np.arange(m), np.arange(m), m + np.arange(len(kidx))])
    cols = np.concatenate([a, b, kidx])
    mat = sp.csr_matrix((np.ones(len(rows)), (rows, cols)), shape=(m + len(kidx), n))
    rhs = np.concatenate([sums, kval]) / scale
    # least squares through the normal equations, on the clusters where they are regular
    # (M^T M is the signless Laplacian: positive definite on a cluster with an odd cycle or a
    # known radius), then one step of refinement
    take = np.flatnonzero(good[comp])
    sol = np.full(n, np.nan)
    if len(take):
        sub = mat[:, take].tocsr()
        keep = np.flatnonzero(np.diff(sub.indptr))  # equations that involve these radii
        sub = sub[keep]
        lu = splu((sub.T @ sub).tocsc(), permc_spec="MMD_AT_PLUS_A")
        x = lu.solve(sub.T @ rhs[keep])
        x += lu.solve(sub.T @ (rhs[keep] - sub @ x))
        sol[take] = x * scale
    with np.errstate(invalid="ignore"):
        misfit = np.abs(sol[a] + sol[b] - sums) / sums if m else np.empty(0)
    misfit = np.where(np.isnan(misfit), 0.0, misfit)
    worst = np.zeros(n_comp)
    np.maximum.at(worst, comp[a], misfit)
    good &= worst <= NETWORK_TOLERANCE
    determined = good[comp]
    return ids, np.where(determined, sol, np.nan), determined


def lookup(ids: np.ndarray, radius_ids: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """Radii of ``ids`` from sorted ``radius_ids`` and their ``radii``.

    Returns
    -------
    numpy.ndarray
        Radius per id; -1 marks ids that are not among ``radius_ids``.
    """
    pos = np.searchsorted(radius_ids, ids)
    pos = np.clip(pos, 0, max(len(radius_ids) - 1, 0))
    found = (radius_ids[pos] == ids) if len(radius_ids) else np.zeros(len(ids), bool)
    return np.where(found, radii[pos] if len(radii) else 0.0, -1.0)


def pair_radii(cols: Mapping[str, np.ndarray], box=None, periodic=None, triclinic=False,
               atoms: tuple[np.ndarray, np.ndarray] | None = None,
               known: Mapping[int, float] | None = None) -> PairRadii:
    """R* of every pair contact of a snapshot, from the best source available.

    Parameters
    ----------
    cols
        Columns of a pair snapshot (:func:`taplab.workflow.dumps.iter_local`).
    box, periodic, triclinic
        The snapshot's box, periodic axes and shape, for the minimum image.
    atoms
        (sorted ids, radii) of the particles at this time step; every id of the contacts
        must be there (the caller checks: :func:`lookup` marks missing ones with -1).
    known
        Particle id -> radius known from wall contacts, for the network solve.
    """
    n = len(cols["overlap"]) if "overlap" in cols else len(next(iter(cols.values())))
    source = np.full(n, SOURCES.index("estimate"), np.int8)
    r_eff = np.full(n, np.nan)
    sums = np.full(n, np.nan)
    radii: dict[int, float] = {}
    if atoms is not None:
        ri = lookup(cols["id_i"], *atoms)
        rj = lookup(cols["id_j"], *atoms)
        return PairRadii(reduced_radius(ri, rj), np.zeros(n, np.int8), ri + rj)
    if "pos_i" not in cols or "overlap" not in cols:
        return PairRadii(r_eff, source, sums)
    branch = branch_vectors(cols["pos_i"], cols["pos_j"], box, periodic, triclinic)
    dist = np.linalg.norm(branch, axis=1)
    overlap = np.asarray(cols["overlap"], float)
    sums = dist + overlap

    def take(values: np.ndarray, name: str) -> None:
        new = np.isnan(r_eff) & np.isfinite(values)
        r_eff[new] = values[new]
        source[new] = SOURCES.index(name)

    if "contact_area" in cols:
        take(area_r_eff(dist, overlap, cols["contact_area"]), "contactArea")
    if "contact_point" in cols:
        ri, rj = point_radii(cols["pos_i"], branch, overlap, cols["contact_point"], box,
                             periodic, triclinic)
        take(reduced_radius(ri, rj), "contactPoint")
        if "id_i" in cols:
            ok = np.isfinite(ri)
            radii.update(zip(cols["id_i"][ok].tolist(), ri[ok].tolist(), strict=True))
            radii.update(zip(cols["id_j"][ok].tolist(), rj[ok].tolist(), strict=True))
    left = np.isnan(r_eff)
    if left.any() and "id_i" in cols:
        ids, rad, det = network_radii(cols["id_i"], cols["id_j"], sums, {**(known or {}),
                                                                         **radii})
        ri = lookup(cols["id_i"], ids, rad)
        rj = lookup(cols["id_j"], ids, rad)
        with np.errstate(invalid="ignore"):
            take(np.where((ri > 0) & (rj > 0), reduced_radius(ri, rj), np.nan), "network")
        radii.update(zip(ids[det].tolist(), rad[det].tolist(), strict=True))
    est = np.isnan(r_eff)
    bound = 0.0
    if est.any():
        r_eff[est] = sums[est] / 4.0
        sizes = np.array(list(radii.values())) if radii else sums[np.isfinite(sums)] / 2.0
        lo, hi = float(np.min(sizes)), float(np.max(sizes))
        bound = (hi - lo) ** 2 / (4.0 * lo * hi) if lo > 0 else float("inf")
    return PairRadii(r_eff, source, sums, bound, radii)


def wall_radii(cols: Mapping[str, np.ndarray],
               atoms: tuple[np.ndarray, np.ndarray] | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """R* (= the particle's radius) of every wall contact, and its source index.

    Parameters
    ----------
    cols
        Columns of a wall snapshot.
    atoms
        (sorted ids, radii) of the particles at this time step, if known.

    Returns
    -------
    r_eff, source
        R* per contact (m) from ``atoms`` when given, else from ``contactArea`` and
        ``delta``, else from ``pos`` and ``delta`` (NaN where none is available; -1 for a
        particle missing from ``atoms``), and the index into :data:`SOURCES` per contact.
    """
    n = len(next(iter(cols.values()))) if cols else 0
    if atoms is not None:
        return lookup(cols["id_particle"], *atoms), np.zeros(n, np.int8)
    r = np.full(n, np.nan)
    source = np.full(n, SOURCES.index("estimate"), np.int8)
    if "overlap" not in cols:
        return r, source
    overlap = np.asarray(cols["overlap"], float)
    if "contact_area" in cols:
        with np.errstate(divide="ignore", invalid="ignore"):
            ra = (np.asarray(cols["contact_area"]) / (np.pi * overlap) + overlap) / 2.0
        ok = (overlap > 0) & np.isfinite(ra) & (ra > 0)
        r[ok] = ra[ok]
        source[ok] = SOURCES.index("contactArea")
    if "pos_contact" in cols:
        rp = np.linalg.norm(np.asarray(cols["pos_particle"]) - np.asarray(cols["pos_contact"]),
                            axis=1) + overlap
        new = np.isnan(r)
        r[new] = rp[new]
        source[new] = SOURCES.index("pos")
    return r, source
