"""Statistics of the contact network of one rest state, as the contact (trap) model sees it.

Contact mechanics (LIGGGHTS 3.8, ``model hertz tangential history``)
-------------------------------------------------------------------
From the manual page ``gran_model_hertz`` (``doc/gran_model_hertz.txt`` and the equation images
``Eqs/pair_gran_html_m5aad056c.png``, ``Eqs/pair_gran_html_m225ba7de.png``), for two
particles of radii R1, R2, Young's moduli Y1, Y2, Poisson ratios nu1, nu2 and overlap delta::

    1/Y* = (1 - nu1^2)/Y1 + (1 - nu2^2)/Y2
    1/G* = 2 (2 - nu1)(1 + nu1)/Y1 + 2 (2 - nu2)(1 + nu2)/Y2
    1/R* = 1/R1 + 1/R2                      (a mesh wall has R2 = infinity: R* = R1)
    k_n = 4/3 Y* sqrt(R* delta)             k_t = 8 G* sqrt(R* delta)

and ``gran_tangential_history``: the tangential spring force is ``k_t * history`` (history is
the tangential displacement, metres), truncated so that ``k_t |history| <= mu F_n``. The walls
of a taplab run are of the beads' material, so one (E, nu, mu) serves pairs and walls.

Why the Coulomb test uses the spring
------------------------------------
The tangential force that LIGGGHTS reports is the spring plus the tangential dashpot
``-gamma_t v_t``. The truncation (the Coulomb limit) acts on the spring alone, and the dashpot
part is only added on steps that do not slide. On a lightly loaded contact the dashpot part of a
slowly creeping bead can exceed ``mu F_n`` by orders of magnitude, so ``|F_t| / (mu F_n)``
ranks contacts by velocity noise, not by how close they are to sliding. The elastic ratio
``k_t |history| / (mu F_n)`` is 1 on a contact that slid on its last step (to within the normal
dashpot's share of F_n, < 1e-3 at rest) and below 1 on every other one, which is the quantity
the trap model's ``sigma_t / sigma_n`` stands for.

Model variables
---------------
For each contact: ``sigma_n = |F_n|`` and ``sigma_t = k_t |history|`` (elastic tangential force),
the mobilisation ``m = sigma_t / (mu sigma_n)`` and the trap depth
``(mu sigma_n - sigma_t) / <sigma_n>`` (distance to the Coulomb limit in units of the mean
normal force; the paper takes mu = 1).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from taplab.workflow.errors import DataError, InputError

#: Mobilisation above which a contact counts as being at the Coulomb limit. The spring is
#: truncated to exactly mu F_n on a sliding step; what remains is the round-off of the dump
#: (12 significant digits in taplab decks, 6 with LIGGGHTS' default %g) and the change of F_n by
#: normal damping at a rest state where bead speeds are ~1e-6 m/s; both stay below 1e-3.
COULOMB_TOLERANCE = 1e-3

#: A particle with fewer force-bearing contacts (walls included) is a rattler: with friction
#: a sphere can be held by two opposite contacts, never by one plus gravity inside the pack.
RATTLER_MIN_CONTACTS = 2


@dataclass(frozen=True)
class Material:
    """Material of the beads (and walls) needed to read the tangential spring.

    Parameters
    ----------
    youngs_modulus
        Young's modulus E, Pa.
    poisson_ratio
        Poisson ratio nu.
    friction
        Coulomb friction coefficient mu.
    """

    youngs_modulus: float
    poisson_ratio: float
    friction: float

    def __post_init__(self):
        if not self.youngs_modulus > 0:
            raise InputError("youngs_modulus", self.youngs_modulus, "> 0 Pa")
        if not -1.0 < self.poisson_ratio < 0.5:
            raise InputError("poisson_ratio", self.poisson_ratio, "between -1 and 0.5")
        if not self.friction > 0:
            raise InputError("friction", self.friction, "> 0")

    @property
    def effective_youngs(self) -> float:
        """Y* of two bodies of this material, Pa."""
        return self.youngs_modulus / (2.0 * (1.0 - self.poisson_ratio ** 2))

    @property
    def effective_shear(self) -> float:
        """G* of two bodies of this material, Pa (Di Renzo & Di Maio 2005, as in LIGGGHTS)."""
        nu = self.poisson_ratio
        return self.youngs_modulus / (4.0 * (2.0 - nu) * (1.0 + nu))

    def stiffness(self, overlap: np.ndarray, r_eff: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hertz-Mindlin stiffnesses (k_n, k_t) in N/m for given overlaps and R* (both m)."""
        root = np.sqrt(np.clip(r_eff * overlap, 0.0, None))
        return 4.0 / 3.0 * self.effective_youngs * root, 8.0 * self.effective_shear * root


def reduced_radius(r_i: np.ndarray | float, r_j: np.ndarray | float | None = None
                   ) -> np.ndarray:
    """Hertz's R* = r_i r_j / (r_i + r_j) of two spheres; a sphere on a wall (``r_j`` None)
    has R* = r_i. The one place R* is formed from radii: every stiffness and every Coulomb
    range of the package rests on it."""
    r_i = np.asarray(r_i, float)
    if r_j is None:
        return r_i
    r_j = np.asarray(r_j, float)
    return r_i * r_j / (r_i + r_j)


def pair_effective_radius(pairs: Mapping[str, np.ndarray],
                          radius_of: Mapping[int, float] | None = None,
                          radii: tuple[np.ndarray, np.ndarray] | None = None,
                          box: np.ndarray | None = None,
                          period: np.ndarray | None = None) -> np.ndarray:
    """R* = r_i r_j / (r_i + r_j) of every pair contact, m.

    Radii come from ``radii`` (arrays aligned with the pairs), else from ``radius_of`` (id ->
    radius), else from the contact geometry: r_i + r_j = |x_j - x_i| + delta, and R* is taken
    as (r_i + r_j)/4. That is exact for equal radii and otherwise *high*, by
    (r_i - r_j)^2 / (4 r_i r_j) (0.2 % for 21.5 and 23.5 um beads, 5.6 % at a radius ratio of
    1.6), which makes k_t high by half as much. :func:`taplab.analysis.contact_radii.pair_radii`
    gets the exact R* from the other columns of a dump when it can. Contacts across a periodic
    boundary need ``period`` (3,) (``inf`` on open axes) or ``box`` (3, 2) for the minimum
    image of their branch vector.
    """
    if radii is not None:
        ri, rj = (np.asarray(r, float) for r in radii)
        return reduced_radius(ri, rj)
    if radius_of is not None:
        ri = _radii_of(radius_of, pairs["id_i"], "id_i")
        rj = _radii_of(radius_of, pairs["id_j"], "id_j")
        return reduced_radius(ri, rj)
    d = np.asarray(pairs["pos_j"], float) - np.asarray(pairs["pos_i"], float)
    if period is None and box is not None:
        period = np.diff(np.asarray(box, float), axis=1)[:, 0]
    if period is not None:
        length = np.asarray(period, float)
        ok = np.isfinite(length) & (length > 0)
        d[:, ok] -= length[ok] * np.rint(d[:, ok] / length[ok])
    return (np.linalg.norm(d, axis=1) + np.asarray(pairs["overlap"], float)) / 4.0


def _radii_of(radius_of: Mapping[int, float], ids: np.ndarray, field: str) -> np.ndarray:
    try:
        return np.array([radius_of[int(k)] for k in ids], float)
    except KeyError as exc:
        raise DataError(f"particle {exc.args[0]} of a contact ({field}) has no known radius "
                        "(not among the particles given)") from None


@dataclass
class ContactForces:
    """Per-contact variables of one rest state (pairs and walls stacked, pairs first).

    Attributes
    ----------
    fn
        Normal force magnitude sigma_n, N.
    ft
        Elastic tangential force sigma_t = k_t |history|, N.
    ft_raw
        Magnitude of the reported tangential force (spring plus dashpot), N.
    kt
        Tangential stiffness, N/m.
    is_wall
        True for particle-wall contacts.
    friction
        Coulomb coefficient mu used.
    """

    fn: np.ndarray
    ft: np.ndarray
    ft_raw: np.ndarray
    kt: np.ndarray
    is_wall: np.ndarray
    friction: float

    @property
    def mobilisation(self) -> np.ndarray:
        """sigma_t / (mu sigma_n); exactly 1 at the Coulomb limit."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.fn > 0, self.ft / (self.friction * self.fn), np.nan)

    @property
    def raw_mobilisation(self) -> np.ndarray:
        """|F_t| / (mu |F_n|) from the reported force, for comparison only (see module doc)."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.fn > 0, self.ft_raw / (self.friction * self.fn), np.nan)

    def depth(self, scale: float | None = None) -> np.ndarray:
        """Trap depth (mu sigma_n - sigma_t) / scale; scale defaults to <sigma_n>."""
        scale = float(np.mean(self.fn)) if scale is None else scale
        return (self.friction * self.fn - self.ft) / scale

    def at_limit(self, tolerance: float = COULOMB_TOLERANCE) -> np.ndarray:
        """Contacts whose spring sits at the Coulomb limit."""
        return np.nan_to_num(self.mobilisation) >= 1.0 - tolerance


def contact_forces(material: Material, pairs: Mapping[str, np.ndarray] | None = None,
                   walls: Mapping[str, np.ndarray] | None = None,
                   radius_of: Mapping[int, float] | None = None,
                   pair_radii: tuple[np.ndarray, np.ndarray] | None = None,
                   wall_radii: np.ndarray | None = None,
                   box: np.ndarray | None = None,
                   period: np.ndarray | None = None,
                   pair_r_eff: np.ndarray | None = None) -> ContactForces:
    """Model variables of every contact of a rest state.

    Parameters
    ----------
    material
        Bead (and wall) material.
    pairs, walls
        Columns of pair and wall contacts as read by :mod:`taplab.workflow.dumps` (need
        ``force_normal``, ``force_tangential``, ``history``, ``overlap``; pairs also
        ``pos_i, pos_j`` when no radii are given). The first three history values are taken
        as the tangential spring, which is all of it for ``tangential history``; with other
        history-carrying models check that their values come after it.
    radius_of
        Particle id -> radius (m), if known.
    pair_radii, wall_radii
        Radii aligned with the contacts, if known (take precedence over ``radius_of``).
    box, period
        (3, 2) box bounds or (3,) periods, for periodic pair contacts when no radii are known.
    pair_r_eff
        R* of each pair contact, if known (takes precedence over every radius above).
    """
    parts = []
    if pairs is not None and len(pairs["overlap"]):
        r_eff = (np.asarray(pair_r_eff, float) if pair_r_eff is not None else
                 pair_effective_radius(pairs, radius_of, pair_radii, box, period))
        parts.append(_forces(material, pairs, r_eff, False))
    if walls is not None and len(walls["overlap"]):
        if wall_radii is not None:
            r_eff = np.asarray(wall_radii, float)
        elif radius_of is not None:
            r_eff = _radii_of(radius_of, walls["id_particle"], "id_particle")
        else:
            # the wall compute's delta is r - |contact point - centre|
            gap = np.linalg.norm(np.asarray(walls["pos_contact"]) - np.asarray(
                walls["pos_particle"]), axis=1)
            r_eff = gap + np.asarray(walls["overlap"], float)
        parts.append(_forces(material, walls, r_eff, True))
    if not parts:
        empty = np.empty(0)
        return ContactForces(empty, empty, empty, empty, np.empty(0, bool), material.friction)
    cat = [np.concatenate(a) for a in zip(*parts, strict=True)]
    return ContactForces(cat[0], cat[1], cat[2], cat[3], cat[4].astype(bool), material.friction)


def _forces(material: Material, cols, r_eff, is_wall: bool):
    overlap = np.asarray(cols["overlap"], float)
    _, kt = material.stiffness(overlap, r_eff)
    fn = np.linalg.norm(np.asarray(cols["force_normal"], float), axis=1)
    ft = kt * np.linalg.norm(np.asarray(cols["history"], float)[:, :3], axis=1)
    ft_raw = np.linalg.norm(np.asarray(cols["force_tangential"], float), axis=1)
    return fn, ft, ft_raw, kt, np.full(len(fn), is_wall)


# --------------------------------------------------------------------------- coordination


def coordination(pair_ids: tuple[np.ndarray, np.ndarray], wall_ids: np.ndarray | None = None,
                 particle_ids: np.ndarray | None = None, bearing: np.ndarray | None = None,
                 min_contacts: int = RATTLER_MIN_CONTACTS) -> dict[str, float]:
    """Mean coordination number with and without rattlers.

    Parameters
    ----------
    pair_ids
        (id_i, id_j) of the pair contacts.
    wall_ids
        Particle id of each wall contact (a wall contact counts once, for the particle).
    particle_ids
        Every particle of the pack; when omitted, only particles that touch something are
        known, and ``coordination`` is an upper bound.
    bearing
        Mask of force-bearing contacts (pairs then walls) used for rattler removal; all by
        default.
    min_contacts
        Particles with fewer force-bearing contacts are removed, repeatedly (removing one can
        make a neighbour a rattler).

    Returns
    -------
    dict
        ``coordination`` (2 N_pairs + N_walls) / N_particles, ``coordination_no_rattlers``,
        ``rattler_fraction``, ``n_particles``.
    """
    ii, jj = (np.asarray(a, np.int64) for a in pair_ids)
    ww = np.empty(0, np.int64) if wall_ids is None else np.asarray(wall_ids, np.int64)
    if particle_ids is None:
        particle_ids = np.unique(np.concatenate([ii, jj, ww]))
    particle_ids = np.unique(np.asarray(particle_ids, np.int64))
    n_p = len(particle_ids)
    if n_p == 0:
        return {"coordination": float("nan"), "coordination_no_rattlers": float("nan"),
                "rattler_fraction": float("nan"), "n_particles": 0}
    z_all = (2 * len(ii) + len(ww)) / n_p
    if bearing is None:
        bearing = np.ones(len(ii) + len(ww), bool)
    bp, bw = bearing[:len(ii)], bearing[len(ii):]
    pi = np.searchsorted(particle_ids, ii[bp])
    pj = np.searchsorted(particle_ids, jj[bp])
    pw = np.searchsorted(particle_ids, ww[bw])
    alive = np.ones(n_p, bool)
    while True:
        live_pair = alive[pi] & alive[pj]
        count = (np.bincount(pi[live_pair], minlength=n_p)
                 + np.bincount(pj[live_pair], minlength=n_p)
                 + np.bincount(pw[alive[pw]], minlength=n_p))
        drop = alive & (count < min_contacts)
        if not drop.any():
            break
        alive &= ~drop
    n_alive = int(alive.sum())
    z_nr = float(count[alive].sum() / n_alive) if n_alive else float("nan")
    return {"coordination": float(z_all), "coordination_no_rattlers": z_nr,
            "rattler_fraction": 1.0 - n_alive / n_p, "n_particles": n_p}


# --------------------------------------------------------------------------- distributions


@dataclass
class Histogram:
    """A normalised histogram: ``density`` integrates to 1 over ``edges``."""

    edges: np.ndarray
    density: np.ndarray
    counts: np.ndarray

    @property
    def centres(self) -> np.ndarray:
        """Bin centres."""
        return 0.5 * (self.edges[1:] + self.edges[:-1])


def histogram(values: np.ndarray, edges: np.ndarray) -> Histogram:
    """Probability density of ``values`` on ``edges``, normalised by all finite values."""
    values = np.asarray(values, float)
    values = values[np.isfinite(values)]
    counts, edges = np.histogram(values, bins=edges)
    with np.errstate(invalid="ignore", divide="ignore"):
        density = counts / (max(len(values), 1) * np.diff(edges))
    return Histogram(np.asarray(edges, float), density, counts)


def fit_exponential_tail(f: np.ndarray, lower: float = 1.0) -> dict[str, float]:
    """Fit P(f) ~ A exp(-beta f) above ``lower`` (f in units of the mean) by maximum likelihood.

    For an exponential tail the maximum-likelihood decay rate of the values above the
    threshold is ``beta = 1 / mean(f - lower)``, with standard error ``beta / sqrt(n)``; unlike
    a least-squares line through log-histogram bins it does not depend on the binning nor
    drop the empty bins of the tail. Mueth et al. (PRE 57, 3164, 1998) report beta ~ 1.5 and
    Radjai et al. (PRL 77, 274, 1996) beta ~ 1.4 for static packs.
    """
    f = np.asarray(f, float)
    tail = f[np.isfinite(f) & (f > lower)]
    n = len(tail)
    if n < 5:
        return {"beta": float("nan"), "beta_stderr": float("nan"), "n_tail": n,
                "tail_fraction": n / max(len(f), 1), "lower": lower}
    beta = 1.0 / float(np.mean(tail - lower))
    return {"beta": beta, "beta_stderr": beta / np.sqrt(n), "n_tail": n,
            "tail_fraction": n / len(f), "lower": lower}


#: Default bins of the normal force in units of its mean.
LINEAR_BINS = np.linspace(0.0, 6.0, 31)
LOG_BINS = np.logspace(-3, np.log10(8.0), 31)


@dataclass
class RestStateStats:
    """Contact statistics of one rest state; see :func:`rest_state_stats`."""

    n_contacts: int
    n_pair_contacts: int
    n_wall_contacts: int
    mean_fn: float
    fraction_at_coulomb_limit: float
    fraction_at_coulomb_limit_raw: float
    coordination: dict[str, float]
    tail: dict[str, float]
    fn_linear: Histogram
    fn_log: Histogram
    mobilisation: Histogram
    depth: Histogram
    joint_edges: tuple[np.ndarray, np.ndarray]
    joint_density: np.ndarray
    extra: dict[str, float] = field(default_factory=dict)

    def summary(self) -> dict[str, float]:
        """Scalar results (for JSON)."""
        out = {
            "n_contacts": self.n_contacts,
            "n_pair_contacts": self.n_pair_contacts,
            "n_wall_contacts": self.n_wall_contacts,
            "mean_fn": self.mean_fn,
            "fraction_at_coulomb_limit": self.fraction_at_coulomb_limit,
            "fraction_at_coulomb_limit_raw_ratio": self.fraction_at_coulomb_limit_raw,
            "tail_beta": self.tail["beta"],
            "tail_beta_stderr": self.tail["beta_stderr"],
        }
        out.update(self.coordination)
        out.update(self.extra)
        return out


def rest_state_stats(forces: ContactForces, pair_ids: tuple[np.ndarray, np.ndarray],
                     wall_ids: np.ndarray | None = None,
                     particle_ids: np.ndarray | None = None,
                     tolerance: float = COULOMB_TOLERANCE) -> RestStateStats:
    """Distributions and scalars of one rest state.

    Normal forces are scaled by their mean over all contacts (pairs and walls); the joint
    distribution P(sigma_n, sigma_t) is on [0, 4] x [0, 4 mu] in units of <sigma_n>.
    """
    fn = forces.fn
    n = len(fn)
    mean_fn = float(np.mean(fn)) if n else float("nan")
    f = fn / mean_fn if n else fn
    bearing = fn > 0
    coord = coordination(pair_ids, wall_ids, particle_ids, bearing)
    mob = forces.mobilisation
    at_lim = forces.at_limit(tolerance)
    raw = np.nan_to_num(forces.raw_mobilisation) >= 1.0 - tolerance
    st = forces.ft / mean_fn if n else fn
    jn = np.linspace(0, 4, 41)
    jt = np.linspace(0, 4 * forces.friction, 41)
    joint, _, _ = np.histogram2d(f, st, bins=(jn, jt))
    with np.errstate(invalid="ignore", divide="ignore"):
        joint = joint / (max(n, 1) * np.outer(np.diff(jn), np.diff(jt)))
    n_wall = int(forces.is_wall.sum())
    return RestStateStats(
        n_contacts=n, n_pair_contacts=n - n_wall, n_wall_contacts=n_wall, mean_fn=mean_fn,
        fraction_at_coulomb_limit=float(at_lim.mean()) if n else float("nan"),
        fraction_at_coulomb_limit_raw=float(raw.mean()) if n else float("nan"),
        coordination=coord,
        tail=fit_exponential_tail(f),
        fn_linear=histogram(f, LINEAR_BINS),
        fn_log=histogram(f, LOG_BINS),
        mobilisation=histogram(mob, np.linspace(0, 1.0 + 2 * tolerance, 51)),
        depth=histogram(forces.depth(mean_fn) if n else fn, np.linspace(0, 3 * forces.friction,
                                                                           31)),
        joint_edges=(jn, jt), joint_density=joint,
        extra={"mean_mobilisation": (float(np.nanmean(mob)) if np.isfinite(mob).any()
                                     else float("nan")),
               "median_depth": float(np.median(forces.depth(mean_fn))) if n else float("nan")},
    )
