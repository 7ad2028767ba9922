"""Spectral solver of the mean-field trap model: quadrature, eigenmodes and exact kernels.

The derivation is in :mod:`taplab.analysis.trap.model`. This module holds the numerics:

* :func:`depth_quadrature` — graded Gauss-Legendre panels in the trap depth ``u``;
* :func:`spectrum` — the modes ``(lam, w)`` of :math:`-\\mathrm{diag}(\\omega) + s s^T`;
* :func:`evolve`, :func:`phi` — the exact time dependences in both clocks;
* :func:`lanczos_reduce` — Gauss rules for a large discrete measure in :math:`-\\ln\\omega`,
  so that general inputs (a 2D grid of cells) reduce to a few hundred nodes.

Clocks: ``"continuous"`` evolves a mode of rate ``lam`` as :math:`e^{\\lambda t}`, ``"taps"``
as :math:`(1+\\lambda)^n`; a contact of yield probability :math:`\\omega` survives as
:math:`e^{-\\omega t}` or :math:`(1-\\omega)^n`.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import dataclass

import numpy as np

CLOCKS = ("continuous", "taps")

#: logarithms are floored here so that 0**0 = 1 and 0**n = 0 without NaN
_LOG_FLOOR = -700.0


def _log_factor(rate: np.ndarray, clock: str) -> np.ndarray:
    """Log of the per-unit-time survival factor of a mode of (negative) rate ``rate``."""
    rate = np.asarray(rate, float)
    if clock == "continuous":
        return rate
    with np.errstate(divide="ignore"):
        return np.maximum(np.log1p(np.maximum(rate, -1.0)), _LOG_FLOOR)


def evolve(rate: np.ndarray, t: np.ndarray, clock: str) -> np.ndarray:
    """``exp(rate t)`` (continuous) or ``(1 + rate)**t`` (taps), ``rate <= 0``, broadcast."""
    return np.exp(_log_factor(rate, clock) * np.asarray(t, float))


def phi(a: np.ndarray, b: np.ndarray, t: np.ndarray, clock: str) -> np.ndarray:
    """Convolution of two modes: :math:`\\int_0^t e^{as}e^{b(t-s)}ds` or its discrete sum.

    Continuous: :math:`(e^{at}-e^{bt})/(a-b)`; taps:
    :math:`\\sum_{k=0}^{n-1}(1+a)^k(1+b)^{n-1-k} = ((1+a)^n-(1+b)^n)/(a-b)`. Both are written
    as ``(largest mode) x (a ratio in [0, 1] or [0, n])`` so that they are positive and exact
    when ``a`` and ``b`` coincide, for any ``t`` (no cancellation, no overflow).
    """
    from scipy import special

    t = np.asarray(t, float)
    la = _log_factor(a, clock)
    lb = _log_factor(b, clock)
    hi = np.maximum(la, lb)
    gap = np.abs(la - lb)
    if clock == "continuous":
        # t e^{hi t} (1 - e^{-gap t})/(gap t); exprel(-y) = (1 - e^{-y})/y
        return t * np.exp(hi * t) * special.exprel(-gap * t)
    # (1+a), (1+b) as exponentials of their logs: sum = e^{hi (n-1)} (1 - r^n)/(1 - r)
    safe = np.where(gap > 0, gap, 1.0)
    ratio = np.where(gap > 0, np.expm1(-safe * t) / np.expm1(-safe), t)
    out = np.exp(hi * (t - 1.0)) * ratio
    return np.where(t > 0, out, 0.0)


@dataclass(frozen=True)
class Spectrum:
    """Modes of the rank-one-coupled loss matrix.

    ``F(t) = sum_i w_i evolve(lam_i, t)`` is the yield frequency from the injection measure.

    Attributes
    ----------
    lam
        Mode rates, in ``[-max(omega), 0]``, ascending.
    w
        Mode weights ``(Q^T s)_i^2``, positive; their sum is ``F(0) = sum p omega``.
    """

    lam: np.ndarray
    w: np.ndarray


def spectrum(omega: np.ndarray, p: np.ndarray, conserved: bool = False,
             frozen: float | None = None) -> Spectrum:
    """The modes of :math:`-\\mathrm{diag}(\\omega) + s s^T`, :math:`s = \\sqrt{p\\,\\omega}`.

    This is :math:`D^{-1} A D` with :math:`A = -\\mathrm{diag}(\\omega) + p\\,\\omega^T` and
    :math:`D = \\mathrm{diag}(\\sqrt{p/\\omega})`, so it shares the spectrum of ``A``. A diagonal
    plus a rank-one term, its rates solve :math:`\\sum_i p_i\\omega_i/(\\omega_i+\\lambda) = 1`.
    With :math:`\\sum_i p_i = 1 - p_0` (``p_0`` the frozen reservoir) that is
    :math:`\\lambda\\,G(\\lambda) = 0`, :math:`G = \\sum_i p_i/(\\omega_i+\\lambda)
    + p_0/\\lambda`: the 0 of mass conservation when ``p_0 = 0``, and one root of ``G``
    between each two consecutive poles (the reservoir is a pole at 0). Written so, no sum of
    order one cancels against the 1: ``G``'s terms are each accurate, and each root is
    bisected from its nearest pole (:func:`_secular_roots`) to a *relative* error of a few
    ulps. A dense eigensolver's error is absolute, ~1e-16 max(omega): on the deepest traps
    (omega ~ 1e-17 at dsigma/sigma0 = 1) that is the whole rate; it showed as a mass defect of
    1e-7 at t = 1e9, its size set by the LAPACK build and the processor. A mode's weight is
    :math:`(q^T s)^2 = 1 / \\sum_i p_i\\omega_i / (\\omega_i + \\lambda)^2`.

    Parameters
    ----------
    omega, p
        Yield probabilities (rates) of the nodes and their injection weights.
    conserved
        ``sum(p) = 1``: no frozen reservoir, the top rate is exactly 0.
    frozen
        The frozen reservoir ``p_0`` when not ``conserved`` (default ``1 - sum(p)``).
    """
    omega = np.asarray(omega, float)
    p = np.asarray(p, float)
    p0 = 0.0 if conserved else max(1.0 - float(p.sum()) if frozen is None else frozen, 0.0)
    lam_parts, w_parts = [], []
    # deflation: a node without weight, or at omega = 0, is a mode -omega of weight zero (its
    # eigenvector is orthogonal to s); a node at omega = 0 adds its weight to the reservoir
    live = (p > 0) & (omega > 0)
    if not conserved:
        p0 += float(p[(p > 0) & (omega <= 0)].sum())
    lam_parts.append(-omega[~live])
    poles, first, inverse = np.unique(omega[live], return_index=True, return_inverse=True)
    weight = np.bincount(inverse, weights=p[live], minlength=poles.size)
    # a second node at the same omega: one pole of the summed weight, and a mode of weight 0
    repeated = np.setdiff1d(np.arange(np.count_nonzero(live)), first)
    lam_parts.append(-omega[live][repeated])
    w_parts.append(np.zeros(np.count_nonzero(~live) + repeated.size))
    if poles.size:
        lam, w = _secular_roots(poles, weight, p0)
        lam_parts.append(lam)
        w_parts.append(w)
    lam = np.concatenate(lam_parts)
    w = np.concatenate(w_parts)
    # the exact rates lie in [-max omega, 0]
    lam = np.clip(lam, -float(omega.max(initial=1.0)), 0.0)
    order = np.argsort(lam, kind="stable")
    return Spectrum(lam=lam[order], w=w[order])


#: Bisection steps at most: a bracket of width g shrinks to g 2**-200, far below an ulp of any
#: root not within 1e-60 g of its pole (such a mode has a weight ~(1e-60 g)^2 / s^2: none)
_BISECTIONS = 200


def _secular_roots(poles: np.ndarray, p: np.ndarray, p0: float
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Roots and weights of :math:`G(\\lambda) = \\sum_i p_i/(\\omega_i+\\lambda) + p_0/\\lambda`.

    ``poles`` (the ``omega_i``) ascending, distinct and positive, ``p > 0``, ``p0 >= 0``. With
    ``p0 > 0`` the reservoir is one more pole, at 0; with ``p0 = 0`` the rate 0 is a root of
    the secular equation itself. Root ``k`` lies between two consecutive poles and is written
    ``lambda = -omega_j + mu`` from the pole ``j`` it is nearer to, and every
    ``omega_i + lambda`` as ``(omega_i - omega_j) + mu``, so that no difference of nearly equal
    numbers loses its digits. ``G`` decreases between poles: bisection on ``mu``, all roots at
    once, until every bracket is two adjacent floats.
    """
    if p0 > 0:
        poles = np.concatenate([[0.0], poles])
        p = np.concatenate([[p0], p])
    z = p * poles  # s_i^2; the reservoir's is 0
    n = poles.size
    gap = np.diff(poles)
    k = np.arange(n - 1)
    shift_k = poles[None, :] - poles[k, None]
    # G at the middle of each interval, measured from its right pole -omega_k
    right = (p[None, :] / (shift_k - 0.5 * gap[:, None])).sum(axis=1) > 0.0
    origin = np.where(right, k, k + 1)
    lo = np.where(right, -0.5 * gap, 0.0)
    hi = np.where(right, 0.0, 0.5 * gap)
    shift = poles[None, :] - poles[origin, None]
    for _ in range(_BISECTIONS):
        mid = 0.5 * (lo + hi)
        if np.all((mid == lo) | (mid == hi)):  # every bracket down to adjacent floats
            break
        with np.errstate(divide="ignore"):
            up = (p[None, :] / (shift + mid[:, None])).sum(axis=1) > 0.0
        lo = np.where(up, mid, lo)
        hi = np.where(up, hi, mid)
    mu = 0.5 * (lo + hi)
    with np.errstate(divide="ignore", over="ignore"):
        w = 1.0 / (z[None, :] / (shift + mu[:, None]) ** 2).sum(axis=1)
    lam = -poles[origin] + mu
    if p0 == 0:  # the conserved mass: rate 0, weight 1 / sum p / omega
        lam = np.concatenate([lam, [0.0]])
        w = np.concatenate([w, [1.0 / (p / poles).sum()]])
    return lam, np.where(np.isfinite(w), w, 0.0)


def yield_from_injection(spec: Spectrum, t: np.ndarray, clock: str) -> np.ndarray:
    """``F(t)`` when the initial state equals the injection measure (a positive sum)."""
    t = np.atleast_1d(np.asarray(t, float))
    return evolve(spec.lam[None, :], t[:, None], clock) @ spec.w


def renewal_integral(spec: Spectrum, omega: np.ndarray, t: np.ndarray, clock: str,
                     chunk: int = 4096) -> np.ndarray:
    """:math:`G(\\omega, t) = \\int_0^t F(s) S_\\omega(t-s) ds` for every ``omega`` x ``t``.

    The density of contacts re-injected at a point of yield probability ``omega`` is
    ``P_rej G``. Returns shape ``(len(t), len(omega))``.
    """
    t = np.atleast_1d(np.asarray(t, float))
    omega = np.atleast_1d(np.asarray(omega, float))
    out = np.empty((t.size, omega.size))
    for lo in range(0, omega.size, chunk):
        om = omega[lo:lo + chunk]
        k = phi(spec.lam[None, None, :], -om[None, :, None], t[:, None, None], clock)
        out[:, lo:lo + chunk] = k @ spec.w
    return out


@functools.lru_cache(maxsize=64)
def _legendre(n: int) -> tuple[np.ndarray, np.ndarray]:
    return np.polynomial.legendre.leggauss(n)


def gauss_panels(edges: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Gauss-Legendre nodes and weights, ``n`` per panel between consecutive ``edges``."""
    edges = np.asarray(edges, float)
    x, wx = _legendre(n)
    a = edges[:-1, None]
    h = np.diff(edges)[:, None]
    nodes = a + 0.5 * h * (x[None, :] + 1.0)
    weights = 0.5 * h * wx[None, :]
    return nodes.ravel(), weights.ravel()


def depth_edges(dsigma: float, scale: float, u_max: float, panel: float = 1.0,
                grading: float = 0.15, floor: float = 1e-15, graded: bool = True
                ) -> np.ndarray:
    """Panel edges on ``[0, u_max]`` for integrands smooth on ``min(dsigma, scale)``.

    Uniform panels of width ``panel * min(dsigma, scale)`` resolve both the yield factor
    (scale ``dsigma`` in ``u``) and the rejuvenated density (scale ``scale = mu sigma0``);
    beyond a few ``scale`` the density is a smooth exponential tail and the panels widen
    geometrically. Toward ``u = 0`` the panels shrink geometrically (ratio ``grading``) down to
    ``floor`` times the panel width, which integrates the logarithmic singularity of
    :math:`E_1` to round-off with a fixed number of nodes per panel (``graded=False`` for
    integrands that are smooth at ``u = 0``).
    """
    h = panel * min(dsigma, scale)
    if u_max <= h:
        h = u_max
    k = int(np.ceil(np.log(floor) / np.log(grading))) if graded else 0
    inner = h * grading ** np.arange(k, 0, -1)
    edges = [0.0, *inner.tolist(), h]
    u = h
    while u < u_max:
        # in the smooth exponential tail of E1 the panels may widen, up to the yield scale
        width = h if u < 4 * scale else min(panel * dsigma, h + 0.5 * (u - 4 * scale))
        u = min(u + width, u_max)
        edges.append(u)
    return np.asarray(edges)


def lanczos_reduce(z: np.ndarray, mass: np.ndarray, edges: np.ndarray, n: int
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Replace a discrete measure ``mass`` at points ``z`` by ``n``-point Gauss rules per panel.

    Within each panel of ``edges`` the Lanczos recurrence on :math:`\\mathrm{diag}(z)` started
    from :math:`\\sqrt{mass}` gives the Jacobi matrix of the measure; its eigenvalues and the
    squared first components are the Gauss nodes and (positive) weights, exact for polynomials
    of degree ``2n - 1`` in ``z`` and conserving the panel's mass. Panels holding no more than
    ``n`` points are kept as they are.
    """
    out_z: list[np.ndarray] = []
    out_m: list[np.ndarray] = []
    order = np.argsort(z, kind="stable")
    z, mass = z[order], mass[order]
    bounds = np.searchsorted(z, edges, side="left")
    for lo, hi in itertools.pairwise(bounds):
        if hi <= lo:
            continue
        zk, mk = z[lo:hi], mass[lo:hi]
        total = mk.sum()
        if zk.size <= n or total <= 0:
            out_z.append(zk)
            out_m.append(mk)
            continue
        nodes, weights = gauss_from_measure(zk, mk / total, n)
        out_z.append(nodes)
        out_m.append(weights * total)
    return np.concatenate(out_z), np.concatenate(out_m)


def gauss_from_measure(z: np.ndarray, m: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n``-point Gauss rule (nodes, weights summing to one) of the discrete measure ``m``."""
    from scipy import linalg

    centre = np.sum(m * z)
    spread = np.sqrt(np.sum(m * (z - centre) ** 2))
    if spread <= 1e-14 * max(1.0, abs(centre)):
        return np.array([centre]), np.array([1.0])
    y = (z - centre) / spread  # well-scaled recurrence
    basis = np.zeros((n, z.size))
    basis[0] = np.sqrt(m)
    alpha = np.zeros(n)
    beta = np.zeros(max(n - 1, 0))
    size = n
    for j in range(n):
        v = y * basis[j]
        alpha[j] = basis[j] @ v
        # full re-orthogonalisation: n is small, and it keeps the weights positive and exact
        v -= basis[: j + 1].T @ (basis[: j + 1] @ v)
        v -= basis[: j + 1].T @ (basis[: j + 1] @ v)
        if j + 1 < n:
            b = np.linalg.norm(v)
            if b < 1e-12:
                size = j + 1
                break
            beta[j] = b
            basis[j + 1] = v / b
    theta, vec = linalg.eigh_tridiagonal(alpha[:size], beta[: size - 1])
    return centre + spread * theta, vec[0] ** 2
