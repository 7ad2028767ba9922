"""Independent references for the trap model: a brute-force grid and a Monte Carlo of contacts.

Neither uses the structure the spectral solver exploits; they are what the tests and the
benchmarks compare it with.

* :func:`grid_cells` and :func:`brute_force` — the density on a uniform grid of the cone in
  ``(sigma_n, q = sigma_t / (mu sigma_n))`` (the Jacobian ``mu sigma_n`` removes the
  :math:`1/\\sigma_n` of :math:`P_{rej}`, whose mass in each cell is integrated exactly),
  advanced tap by tap (taps clock, exact in time) or by explicit Euler steps of ``dt``
  (continuous clock: first order in ``dt``, second order in the cell size).
* :func:`monte_carlo_taps` and :func:`monte_carlo_continuous` — ``N`` independent contacts
  drawn from the paper's :math:`P_{rej}`, each yielding with probability :math:`\\omega_y`
  per tap, or at rate :math:`\\omega_y` with exponential waiting times.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from taplab.analysis.trap import forms
from taplab.workflow.errors import InputError


@dataclass(frozen=True)
class GridCells:
    """Cells of the cone with the paper's forms: centres, areas, omega and P_rej mass."""

    sigma_n: np.ndarray
    sigma_t: np.ndarray
    area: np.ndarray
    omega: np.ndarray
    p_mass: np.ndarray


def grid_cells(dsigma: float, sigma0: float = 1.0, mu: float = 1.0, n_sigma_n: int = 200,
               n_q: int = 200, sigma_n_max: float = 12.0) -> GridCells:
    """Uniform ``n_sigma_n x n_q`` cells on ``[0, sigma_n_max] x [0, 1]`` in ``(sigma_n, q)``.

    The rejuvenated mass of a cell is exact, :math:`(e^{-a/\\sigma_0} - e^{-b/\\sigma_0})
    \\Delta q`; the mass beyond ``sigma_n_max`` (``exp(-12)`` = 6e-6 by default) is given to
    the last row so that the total is one. ``omega`` is taken at the cell centre.
    """
    if n_sigma_n < 1 or n_q < 1 or sigma_n_max <= 0:
        raise InputError("grid", (n_sigma_n, n_q, sigma_n_max), "positive sizes")
    edges = np.linspace(0.0, sigma_n_max, n_sigma_n + 1)
    sn = 0.5 * (edges[1:] + edges[:-1])
    q = (np.arange(n_q) + 0.5) / n_q
    row = -np.diff(np.exp(-edges / sigma0))
    row[-1] += np.exp(-sigma_n_max / sigma0)
    SN, Q = np.meshgrid(sn, q, indexing="ij")
    ST = Q * mu * SN
    area = (mu * SN) * (sigma_n_max / n_sigma_n) / n_q
    mass = np.repeat(row[:, None] / n_q, n_q, axis=1)
    omega = forms.omega_paper(SN, ST, dsigma, mu)
    return GridCells(SN.ravel(), ST.ravel(), area.ravel(), omega.ravel(), mass.ravel())


def brute_force(cells: GridCells, times: ArrayLike, clock: str = "taps", dt: float = 1.0,
                m0: np.ndarray | None = None) -> np.ndarray:
    """Yield frequency at ``times`` by stepping the grid density from :math:`P_{rej}`.

    Parameters
    ----------
    cells
        From :func:`grid_cells`.
    times
        Increasing output times; whole taps (taps clock) or multiples of ``dt``.
    clock
        ``"taps"``: the exact map per tap. ``"continuous"``: explicit Euler of step ``dt``.
    dt
        Euler step; ``dt <= 1`` keeps ``1 - omega dt >= 0`` (positivity) since ``omega <= 1``.
    m0
        Initial masses of the cells (default: the rejuvenated ones).

    Returns
    -------
    numpy.ndarray
        ``F`` at ``times``.
    """
    t = np.asarray(times, float)
    if clock not in ("taps", "continuous"):
        raise InputError("clock", clock, "one of continuous, taps")
    step = 1.0 if clock == "taps" else float(dt)
    if not 0 < step <= 1.0:
        raise InputError("dt", dt, "0 < dt <= 1 (explicit Euler loses positivity beyond)")
    k_out = np.rint(t / step).astype(np.int64)
    if np.any(np.abs(k_out * step - t) > 1e-9 * np.maximum(t, 1)) or np.any(np.diff(k_out) < 0):
        raise InputError("times", times, f"increasing multiples of the step {step:g}")
    m = (cells.p_mass if m0 is None else np.asarray(m0, float)).copy()
    p = cells.p_mass
    om = cells.omega
    keep = 1.0 - step * om
    out = np.empty(t.size)
    k = 0
    for i, target in enumerate(k_out):
        while k < target:
            f = om @ m
            m = keep * m + (step * f) * p
            k += 1
        out[i] = om @ m
    return out


def monte_carlo_taps(dsigma: float, n_taps: int, n_contacts: int = 100_000,
                     sigma0: float = 1.0, mu: float = 1.0, seed: int = 0,
                     sigma0_initial: float | None = None) -> np.ndarray:
    """Fraction of ``n_contacts`` independent contacts yielding at each of ``n_taps`` taps.

    Index ``n`` is tap ``n + 1``, matching the taps clock's ``F[n]``. The initial state is
    :math:`P_{rej}`, or the same form with mean normal force ``sigma0_initial`` if given.
    """
    rng = np.random.default_rng(seed)
    sn = rng.exponential(sigma0_initial or sigma0, n_contacts)  # marginal in sigma_n
    st = rng.random(n_contacts) * mu * sn  # uniform on [0, mu sigma_n]
    F = np.empty(n_taps)
    for n in range(n_taps):
        yld = rng.random(n_contacts) < forms.omega_paper(sn, st, dsigma, mu)
        F[n] = yld.mean()
        k = int(yld.sum())
        sn[yld] = rng.exponential(sigma0, k)
        st[yld] = rng.random(k) * mu * sn[yld]
    return F


def monte_carlo_not_yielded(dsigma: float, t_w: int, t: int, n_contacts: int = 100_000,
                            sigma0: float = 1.0, mu: float = 1.0, seed: int = 0,
                            sigma0_initial: float | None = None) -> np.ndarray:
    """Fraction of contacts with no yield during taps ``t_w + 1 .. t_w + k``, ``k = 0..t``.

    Initial state as in :func:`monte_carlo_taps`.
    """
    rng = np.random.default_rng(seed)
    sn = rng.exponential(sigma0_initial or sigma0, n_contacts)
    st = rng.random(n_contacts) * mu * sn
    alive = np.ones(n_contacts, bool)
    out = [1.0]
    for n in range(t_w + t):
        yld = rng.random(n_contacts) < forms.omega_paper(sn, st, dsigma, mu)
        k = int(yld.sum())
        sn[yld] = rng.exponential(sigma0, k)
        st[yld] = rng.random(k) * mu * sn[yld]
        if n >= t_w:
            alive &= ~yld
            out.append(alive.mean())
    return np.asarray(out)


def monte_carlo_continuous(dsigma: float, edges: ArrayLike, n_contacts: int = 100_000,
                           sigma0: float = 1.0, mu: float = 1.0, seed: int = 0,
                           batches: int = 20) -> tuple[np.ndarray, np.ndarray]:
    r"""Yields per contact in each time bin of ``edges`` (continuous clock, exact waiting times).

    Each contact waits an exponential time of rate :math:`\omega_y`, yields, and is re-drawn
    from :math:`P_{rej}`. The expectation of bin ``k`` is :math:`\int F\,dt` over it.

    Returns
    -------
    mean, stderr
        Yields per contact per bin and its standard error from ``batches`` independent
        batches of contacts (a contact may yield many times in a bin, so the counts are not
        Poisson).
    """
    edges = np.asarray(edges, float)
    rng = np.random.default_rng(seed)
    t_end = edges[-1]
    nb = edges.size - 1
    sn = rng.exponential(sigma0, n_contacts)
    st = rng.random(n_contacts) * mu * sn
    clock = np.zeros(n_contacts)
    counts = np.zeros(batches * nb)
    idx = np.arange(n_contacts)
    while idx.size:
        om = forms.omega_paper(sn[idx], st[idx], dsigma, mu)
        with np.errstate(divide="ignore"):
            clock[idx] += rng.exponential(1.0, idx.size) / om
        idx = idx[clock[idx] < t_end]
        b = np.searchsorted(edges, clock[idx], side="right") - 1
        counts += np.bincount((idx % batches) * nb + b, minlength=batches * nb)
        sn[idx] = rng.exponential(sigma0, idx.size)
        st[idx] = rng.random(idx.size) * mu * sn[idx]
    per_batch = counts.reshape(batches, nb) / (n_contacts / batches)
    return per_batch.mean(axis=0), per_batch.std(axis=0, ddof=1) / np.sqrt(batches)
