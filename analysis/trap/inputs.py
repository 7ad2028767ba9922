"""From model inputs to discrete measures over the yield probability ``omega``.

The solver needs only two measures on ``omega`` (see :mod:`taplab.analysis.trap.model`): the
rejuvenated one ``p`` and the initial one ``m0``. This module builds them, with their quadrature
errors under control, for every kind of input:

* the paper's forms: graded Gauss panels in the depth ``u`` (:func:`paper_measures`);
* a depth table ``(u, omega(u), rho_rej(u), rho0(u))`` as DEM measurements give it
  (:func:`table_measures`);
* arbitrary points of the cone with weights, e.g. a ``(sigma_n, sigma_t)`` grid
  (:func:`point_measures`); callables are sampled on :func:`cone_points` first.

Contacts whose yield probability is below ``EPS_FREEZE / horizon`` cannot yield (or be told
apart from never-yielding ones) before ``horizon``: their mass is lumped into a frozen reservoir
with ``omega = 0``, which keeps the total mass exactly one and bounds the neglected yield
frequency by ``EPS_FREEZE / horizon`` per unit mass.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from taplab.analysis.trap import forms, spectral
from taplab.workflow.errors import InputError

#: a contact with omega * horizon below this is frozen over the horizon
EPS_FREEZE = 1e-11
#: how far a given density may be from unit mass before it is refused, not renormalised
NORM_TOL = 1e-3
#: point sets larger than this are reduced by Gauss rules in -ln(omega)
MAX_DIRECT = 1500

Density = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Measures:
    """Discrete measures on the yield probability.

    Attributes
    ----------
    omega_p, p
        Rejuvenated measure: yield probabilities (> 0) and masses.
    p_frozen
        Rejuvenated mass that lands in the frozen reservoir (omega = 0).
    omega_0, m0
        Initial measure, or ``None`` when the initial state is the rejuvenated one.
    m0_frozen
        Initial mass in the frozen reservoir.
    horizon
        Latest time for which the frozen approximation holds.
    """

    omega_p: np.ndarray
    p: np.ndarray
    p_frozen: float
    omega_0: np.ndarray | None
    m0: np.ndarray | None
    m0_frozen: float
    horizon: float

    @property
    def starts_rejuvenated(self) -> bool:
        return self.m0 is None


def _split_frozen(omega: np.ndarray, mass: np.ndarray, horizon: float
                  ) -> tuple[np.ndarray, np.ndarray, float]:
    live = omega * horizon >= EPS_FREEZE
    return omega[live], mass[live], float(mass[~live].sum())


def _normalised(mass_live: np.ndarray, frozen: float, field: str, total: float | None = None
                ) -> tuple[np.ndarray, float]:
    got = float(mass_live.sum() + frozen) if total is None else total
    if not np.isfinite(got) or abs(got - 1.0) > NORM_TOL:
        raise InputError(field, f"integral {got:.6g}", f"a probability density (integral 1 "
                         f"within {NORM_TOL:g}) on 0 <= sigma_t <= mu sigma_n")
    # quadrature leaves a round-off defect: rescale so that mass is conserved exactly
    scale = 1.0 / float(mass_live.sum() + frozen)
    return mass_live * scale, frozen * scale


def paper_measures(dsigma: float, sigma0: float, mu: float, horizon: float, nodes: int,
                   panel: float) -> Measures:
    """Depth quadrature of the paper's forms; the initial state is :math:`P_{rej}`."""
    scale = mu * sigma0
    u_freeze = dsigma * np.log(horizon / EPS_FREEZE)
    u_tail = 38.0 * scale  # rho_rej mass beyond is below 1e-18
    u_max = min(u_freeze, u_tail)
    edges = spectral.depth_edges(dsigma, scale, u_max, panel)
    first = int(np.searchsorted(edges, min(dsigma * panel, scale * panel, u_max) * (1 - 1e-12)))
    # First panel: a Gauss rule for the weight E1 itself (Lanczos on a graded fine rule), so
    # its log singularity costs `nodes` points, not a graded cascade of panels.
    u_in, w_in = spectral.gauss_panels(edges[: first + 1], 16)
    m_in = w_in * forms.rho_rej_paper(u_in, sigma0, mu)
    u0, w0 = spectral.gauss_from_measure(u_in, m_in / m_in.sum(), nodes)
    u1, w1 = spectral.gauss_panels(edges[first:], nodes)
    u = np.concatenate([u0, u1])
    p = np.concatenate([w0 * m_in.sum(), w1 * forms.rho_rej_paper(u1, sigma0, mu)])
    frozen = float(forms.rho_rej_tail(u_max, sigma0, mu))
    omega = np.exp(-u / dsigma)
    omega, p, extra = _split_frozen(omega, p, horizon)
    frozen += extra
    p, frozen = _normalised(p, frozen, "p_rej")
    return Measures(omega, p, frozen, None, None, 0.0, horizon)


def merge_equal(omega: np.ndarray, mass: np.ndarray, rel: float = 1e-12
                ) -> tuple[np.ndarray, np.ndarray]:
    """Merge points whose yield probabilities agree to ``rel``: they evolve identically.

    This is the exact reduction behind the depth variable; it also removes the degenerate
    rates (eigenvectors orthogonal to ``s``) that equal omegas would create.
    """
    order = np.argsort(omega, kind="stable")
    om, m = omega[order], mass[order]
    new_group = np.ones(om.size, bool)
    new_group[1:] = np.diff(om) > rel * om[1:]
    idx = np.cumsum(new_group) - 1
    total = np.bincount(idx, weights=m)
    centre = np.bincount(idx, weights=m * om) / np.where(total > 0, total, 1.0)
    first = om[new_group]
    return np.where(total > 0, centre, first), total


def _reduce(omega: np.ndarray, mass: np.ndarray, nodes: int, panel: float
            ) -> tuple[np.ndarray, np.ndarray]:
    """Merge equal omegas; Gauss rules per panel in ``z = -ln omega`` if still too many."""
    keep = mass > 0
    omega, mass = merge_equal(omega[keep], mass[keep])
    if omega.size <= MAX_DIRECT:
        return omega, mass
    z = -np.log(omega)
    lo, hi = float(z.min()), float(z.max())
    count = max(1, int(np.ceil((hi - lo) / panel)))
    edges = np.linspace(lo, hi, count + 1)
    edges[-1] = np.nextafter(hi, np.inf)
    zr, mr = spectral.lanczos_reduce(z, mass, edges, nodes)
    return np.exp(-zr), mr


def point_measures(omega: np.ndarray, p: np.ndarray, m0: np.ndarray | None, horizon: float,
                   nodes: int, panel: float, field: str = "p_rej") -> Measures:
    """Measures from masses at points (cells of a grid, quadrature nodes of the cone).

    ``p`` and ``m0`` are masses (density times cell weight) at points of yield probability
    ``omega``; ``m0 = None`` starts from the rejuvenated distribution.
    """
    omega = np.asarray(omega, float).ravel()
    p = np.asarray(p, float).ravel()
    if np.any(~np.isfinite(omega)) or np.any((omega < 0) | (omega > 1)):
        raise InputError("omega", "values outside [0, 1]", "a yield probability in [0, 1]")
    if np.any(~np.isfinite(p)) or np.any(p < 0):
        raise InputError(field, "negative or non-finite values", "a density >= 0")
    om_p, mp, fp = _split_frozen(omega, p, horizon)
    mp, fp = _normalised(mp, fp, field)
    om_p, mp = _reduce(om_p, mp, nodes, panel)
    om_0 = mm = None
    f0 = 0.0
    if m0 is not None:
        m0 = np.asarray(m0, float).ravel()
        if np.any(~np.isfinite(m0)) or np.any(m0 < 0):
            raise InputError("p0", "negative or non-finite values", "a density >= 0")
        om_0, mm, f0 = _split_frozen(omega, m0, horizon)
        mm, f0 = _normalised(mm, f0, "p0")
        om_0, mm = _reduce(om_0, mm, nodes, panel)
    return Measures(om_p, mp, fp, om_0, mm, f0, horizon)


def cone_points(dsigma: float, sigma0: float, mu: float, nodes: int, panel: float,
                horizon: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quadrature nodes ``(sigma_n, sigma_t, weight)`` of the cone ``0 <= sigma_t <= mu sigma_n``.

    Normal forces up to ``40 sigma0`` on graded panels; for each, depths ``u = mu sigma_n -
    sigma_t`` on panels of the yield scale down to the freezing depth (so that the yield
    factor is resolved near the Coulomb limit whatever ``sigma_n``), and on panels of the
    force scale below it, where only the mass matters.
    """
    sn_edges = spectral.depth_edges(dsigma, sigma0, 40.0 * sigma0, panel)
    sn, wn = spectral.gauss_panels(sn_edges, nodes)
    u_fine = dsigma * np.log(horizon / EPS_FREEZE)
    sns, sts, ws = [], [], []
    for s, w in zip(sn, wn, strict=True):
        top = mu * s
        u_edges = spectral.depth_edges(dsigma, top, min(top, u_fine), panel, graded=False)
        if top > u_fine:
            # only the mass matters below the freezing depth: panels of the force scale
            deep = np.linspace(u_fine, top, int(np.ceil((top - u_fine) / (2.0 * sigma0))) + 1)
            u_edges = np.concatenate([u_edges, deep[1:]])
        u, wu = spectral.gauss_panels(u_edges, nodes)
        sns.append(np.full(u.size, s))
        sts.append(mu * s - u)
        ws.append(w * wu)
    return np.concatenate(sns), np.concatenate(sts), np.concatenate(ws)


def table_measures(depth: np.ndarray, omega: np.ndarray, rho_rej: np.ndarray,
                   rho0: np.ndarray | None, horizon: float, nodes: int) -> Measures:
    """Measures from depth tables: ``rho`` linear and ``ln omega`` linear between entries."""
    depth = np.asarray(depth, float)
    if depth.ndim != 1 or depth.size < 2 or np.any(np.diff(depth) <= 0) or depth[0] < 0:
        raise InputError("depth", "table", "at least two increasing depths >= 0")
    omega = np.asarray(omega, float)
    if omega.shape != depth.shape or np.any(~(omega > 0)) or np.any(omega > 1):
        raise InputError("omega", "table", "one yield probability in (0, 1] per depth")
    x, wx = np.polynomial.legendre.leggauss(nodes)
    h = np.diff(depth)[:, None]
    frac = 0.5 * (x[None, :] + 1.0)
    u_w = (0.5 * h * wx[None, :]).ravel()
    log_om = np.log(omega)
    om = np.exp(log_om[:-1, None] + frac * np.diff(log_om)[:, None]).ravel()

    def mass(rho: np.ndarray, field: str) -> np.ndarray:
        rho = np.asarray(rho, float)
        if rho.shape != depth.shape or np.any(~np.isfinite(rho)) or np.any(rho < 0):
            raise InputError(field, "table", "one density >= 0 per depth")
        vals = (rho[:-1, None] + frac * np.diff(rho)[:, None]).ravel()
        return u_w * vals

    mp = mass(rho_rej, "rho_rej")
    om_p, mp, fp = _split_frozen(om, mp, horizon)
    mp, fp = _normalised(mp, fp, "rho_rej")
    # long tables: Gauss rules per unit of -ln(omega) keep the matrix small
    om_p, mp = _reduce(om_p, mp, nodes, 1.0)
    om_0 = mm = None
    f0 = 0.0
    if rho0 is not None:
        om_0, mm, f0 = _split_frozen(om, mass(rho0, "rho0"), horizon)
        mm, f0 = _normalised(mm, f0, "rho0")
        om_0, mm = _reduce(om_0, mm, nodes, 1.0)
    return Measures(om_p, mp, fp, om_0, mm, f0, horizon)
