"""The trap model's inputs measured on yield events: omega_y per trap depth, P_rej.

Given the trap depth of each contact before a tap and whether it yielded in the tap
(:mod:`taplab.analysis.yields`), :func:`omega_y` gives the yield probability per depth bin
with exact binomial intervals and fits the model's exponential to it; :func:`p_rej` gives the
joint force density of the contacts a tap renewed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from taplab.analysis.numerics import hessian

#: The fitted dsigma / <sigma_n> is kept within exp(+-LN_DS_BOUND).
LN_DS_BOUND = 12.0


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
