"""Least-squares fits of the paper's laws, each with uncertainties and goodness of fit.

* :func:`fit_stretched_exponential`: ``g(t) = exp(-(t/tau)^alpha)`` at one ``t_w`` (Fig. 2);
* :func:`fit_power_law`: ``tau = A t_w^beta`` with a confidence interval on ``beta`` (Fig. 3);
* :func:`fit_knight`: inverse-logarithmic compaction ``phi(n) = phi_f - dphi/(1 + B ln(1 + n/n0))``
  (Knight et al., PRE 51, 3957, 1995);
* :func:`fit_compaction_stretched`: ``phi(n) = phi_f - (phi_f - phi_0) exp(-(n/n0)^b)``
  (Philippe & Bideau, EPL 60, 677, 2002);
* :func:`weighted_mean`: one exponent from several fits (``alpha`` over ``t_w``).

Uncertainties: when the data carry standard errors they weight the fit; the covariance is
then scaled by the reduced chi-square when that exceeds 1 (the model or the errors are not
the whole story, and the parameter errors should say so). Intervals are 95 % two-sided from
Student's t with the residual degrees of freedom.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from taplab.workflow.errors import InputError

CONFIDENCE = 0.95
#: A stretched-exponential fit measures tau and alpha only with lags inside the decay; below
#: G_LO the finite probe's sampling noise dominates, above G_HI the decay is not yet seen.
G_LO, G_HI = 0.05, 0.95
#: tau is measured only up to this multiple of the longest lag, i.e. while g has decayed to
#: about 1/2 (exp(-(1/2)^0.8) = 0.56) within the lags.
MAX_EXTRAPOLATION = 2.0
#: Upper bound of any packing fraction: close-packed crystal, pi / sqrt(18). The paper's packs
#: crystallise partly, so this, not random close packing, bounds the asymptote.
PHI_MAX = float(np.pi / np.sqrt(18.0))
#: The compaction laws have four parameters; with fewer than four residual degrees of freedom
#: the fit interpolates rather than tests the law.
MIN_COMPACTION_POINTS = 8


@dataclass
class FitResult:
    """Parameters, their errors and the goodness of one fit.

    Attributes
    ----------
    model
        Name of the law.
    names
        Parameter names, in the order of ``values``.
    values, errors
        Best values and 1-sigma standard errors.
    ci
        ``{name: (low, high)}`` 95 % confidence intervals.
    chi2, dof
        (Weighted) sum of squared residuals and residual degrees of freedom.
    r2
        Coefficient of determination of the fitted points.
    aic
        Akaike information criterion ``n ln(chi2/n) + 2 k`` (compares laws on the same data).
    n
        Number of points used.
    success
        False when the optimiser failed or the data do not constrain the parameters.
    message
        Why, when ``success`` is False.
    """

    model: str
    names: tuple[str, ...]
    values: NDArray[np.float64]
    errors: NDArray[np.float64]
    ci: dict[str, tuple[float, float]]
    chi2: float
    dof: int
    r2: float
    aic: float
    n: int
    success: bool = True
    message: str = ""
    cov: NDArray[np.float64] = field(default=None, repr=False)
    _f: Callable[..., NDArray] | None = field(default=None, repr=False)

    @property
    def reduced_chi2(self) -> float:
        """``chi2 / dof`` (nan without degrees of freedom)."""
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    def __getitem__(self, name: str) -> float:
        return float(self.values[self.names.index(name)])

    def error(self, name: str) -> float:
        """Standard error of parameter ``name``."""
        return float(self.errors[self.names.index(name)])

    def predict(self, x: ArrayLike) -> NDArray[np.float64]:
        """The fitted law evaluated at ``x``."""
        if self._f is None:
            raise RuntimeError(f"{self.model}: no fitted function")
        return self._f(np.asarray(x, dtype=float), *self.values)

    def as_dict(self) -> dict:
        """JSON-ready summary."""
        out: dict = {"model": self.model, "success": self.success}
        for i, name in enumerate(self.names):
            out[name] = float(self.values[i])
            out[f"{name}_err"] = float(self.errors[i])
            out[f"{name}_ci95"] = [float(v) for v in self.ci[name]]
        out.update(chi2=self.chi2, dof=self.dof, reduced_chi2=self.reduced_chi2, r2=self.r2,
                   aic=self.aic, n_points=self.n)
        if self.message:
            out["message"] = self.message
        return out


def t_quantile(dof: int) -> float:
    """Student-t quantile of the two-sided :data:`CONFIDENCE` interval with ``dof`` dof."""
    from scipy.stats import t as student

    return float(student.ppf(0.5 + CONFIDENCE / 2, max(dof, 1)))


def _finish(model: str, names: Sequence[str], f: Callable, x: NDArray, y: NDArray,
            sigma: NDArray | None, popt: NDArray, pcov: NDArray, success: bool = True,
            message: str = "") -> FitResult:
    resid = y - f(x, *popt)
    w = np.ones_like(y) if sigma is None else 1.0 / sigma**2
    chi2 = float(np.sum(w * resid**2))
    n, k = len(y), len(popt)
    dof = n - k
    if sigma is None:
        # Unweighted: the residual scatter is the error estimate.
        pcov = pcov * (chi2 / dof if dof > 0 else np.inf)
    elif dof > 0 and chi2 / dof > 1:
        pcov = pcov * (chi2 / dof)
    errors = np.sqrt(np.clip(np.diag(pcov), 0, None))
    if not np.all(np.isfinite(errors)):
        success, message = False, message or "parameters are not constrained by the data"
    q = t_quantile(dof)
    ci = {nm: (float(v - q * e), float(v + q * e)) for nm, v, e in zip(names, popt, errors,
                                                                         strict=True)}
    ss_tot = float(np.sum(w * (y - np.average(y, weights=w)) ** 2))
    r2 = 1.0 - chi2 / ss_tot if ss_tot > 0 else float("nan")
    aic = n * np.log(max(chi2, 1e-300) / n) + 2 * k
    return FitResult(model, tuple(names), np.asarray(popt, float), errors, ci, chi2, dof, r2,
                     float(aic), n, success, message, pcov, f)


def _clean(x: ArrayLike, y: ArrayLike, sigma: ArrayLike | None, what: str, need: int,
           sigma_floor: float = 0.0) -> tuple[NDArray, NDArray, NDArray | None]:
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if x.shape != y.shape:
        raise InputError(f"{what}.shape", (x.shape, y.shape), "equal lengths")
    ok = np.isfinite(x) & np.isfinite(y)
    s = None
    if sigma is not None:
        s = np.asarray(sigma, dtype=float).ravel()
        if s.shape != y.shape:
            raise InputError(f"{what}.sigma.shape", s.shape, f"{y.shape}")
        s = np.sqrt(np.where(np.isfinite(s), s, np.inf) ** 2 + sigma_floor**2)
        ok &= np.isfinite(s) & (s > 0)
        s = s[ok]
    x, y = x[ok], y[ok]
    if len(x) < need:
        raise InputError(f"{what}.n_points", len(x), f">= {need} finite points")
    return x, y, s


# ----------------------------------------------------------------------------- stretched exp


def stretched_exponential(t: ArrayLike, tau: float, alpha: float) -> NDArray[np.float64]:
    """``exp(-(t/tau)^alpha)``."""
    t = np.asarray(t, dtype=float)
    return np.exp(-np.power(np.clip(t, 0, None) / tau, alpha))


def fit_stretched_exponential(t: ArrayLike, g: ArrayLike, g_err: ArrayLike | None = None,
                              sigma_floor: float = 1e-3) -> FitResult:
    """Fit ``g(t) = exp(-(t/tau)^alpha)`` to one correlation function.

    Parameters
    ----------
    t
        Lags in taps (> 0).
    g
        Correlation values in [0, 1].
    g_err
        Standard errors of ``g``; ``sigma_floor`` is added in quadrature so that exactly
        decorrelated (``g = 0``) or frozen (``g = 1``) points with a zero sampling error keep a
        finite weight. 1e-3 is the statistical error of an Eq. 1 average over ~1e5 speckles.

    Returns
    -------
    FitResult
        Parameters ``tau`` [taps] and ``alpha``; ``success`` is False when fewer than two lags
        fall inside the decay (``G_LO < g < G_HI``: ``tau`` is then a bound), when ``tau``
        exceeds ``MAX_EXTRAPOLATION`` times the longest lag, or when the fit does not converge.
    """
    from scipy.optimize import curve_fit

    t, g, s = _clean(t, g, g_err, "g", need=3, sigma_floor=sigma_floor)
    keep = t > 0
    t, g = t[keep], g[keep]
    s = s[keep] if s is not None else None
    if len(t) < 3:
        raise InputError("g.n_points", len(t), ">= 3 lags t > 0")
    # Fit in ln tau: tau spans decades between t_w and the optimiser steps are then uniform.
    def f_log(tt, ln_tau, alpha):
        return stretched_exponential(tt, np.exp(ln_tau), alpha)

    # Start from the linearised law ln(-ln g) = alpha ln t - alpha ln tau on the points
    # that carry information (g well inside (0, 1)).
    mid = (g > 0.02) & (g < 0.98)
    if mid.sum() >= 2:
        a, b = np.polyfit(np.log(t[mid]), np.log(-np.log(g[mid])), 1)
        alpha0 = float(np.clip(a, 0.2, 2.0))
        ln_tau0 = float(-b / a) if a > 0 else float(np.log(np.median(t)))
    else:
        alpha0 = 0.8
        below = t[g < np.exp(-1)]
        ln_tau0 = float(np.log(below.min() if below.size else t.max() * 10))
    ln_tau0 = float(np.clip(ln_tau0, np.log(t.min()) - 10, np.log(t.max()) + 10))
    message, success = "", True
    try:
        popt, pcov = curve_fit(f_log, t, g, p0=[ln_tau0, alpha0], sigma=s,
                               absolute_sigma=s is not None,
                               bounds=([np.log(t.min()) - 30, 0.05], [np.log(t.max()) + 30, 5.0]),
                               max_nfev=5000)
    except (RuntimeError, ValueError) as exc:
        popt, pcov = np.array([ln_tau0, alpha0]), np.full((2, 2), np.inf)
        success, message = False, f"no convergence: {exc}"
    res = _finish("stretched_exponential", ("ln_tau", "alpha"), f_log, t, g, s, popt, pcov,
                  success, message)
    # The fit is a measurement only if the decay is seen: points within (G_LO, G_HI).
    inside = int(np.sum((g > G_LO) & (g < G_HI)))
    if g.min() >= G_HI:
        res.success = False
        res.message = f"g stays above {G_HI}: tau > {t.max():g} is only a lower bound"
    elif g.max() <= G_LO:
        res.success = False
        res.message = f"g is below {G_LO} from the first lag: tau < {t.min():g} (upper bound)"
    elif inside < 2:
        res.success = False
        res.message = (f"only {inside} lag(s) with {G_LO} < g < {G_HI}: tau is bracketed but "
                       "alpha is not measured")
    elif np.exp(res["ln_tau"]) > MAX_EXTRAPOLATION * t.max():
        # g has not come down to ~1/2 within the lags: tau would be an extrapolation.
        res.success = False
        res.message = (f"tau = {np.exp(res['ln_tau']):.3g} is beyond {MAX_EXTRAPOLATION:g} x "
                       f"the longest lag {t.max():g}: extrapolated, not measured")
    # Report tau itself with the delta-method error and the exponentiated interval.
    ln_tau, e = res["ln_tau"], res.error("ln_tau")
    tau = np.exp(ln_tau)
    # An unconstrained fit has an infinite interval; keep it finite and representable.
    lo, hi = np.clip(res.ci["ln_tau"], -700.0, 700.0)

    def f_tau(tt, tau_, alpha):
        return stretched_exponential(tt, tau_, alpha)

    jac = np.diag([tau, 1.0])
    with np.errstate(invalid="ignore", over="ignore"):
        # An unconstrained fit carries an infinite covariance: it stays inf/nan, flagged above.
        cov_tau = jac @ res.cov @ jac
    return FitResult("stretched_exponential", ("tau", "alpha"),
                     np.array([tau, res["alpha"]]), np.array([tau * e, res.error("alpha")]),
                     {"tau": (float(np.exp(lo)), float(np.exp(hi))), "alpha": res.ci["alpha"]},
                     res.chi2, res.dof, res.r2, res.aic, res.n, res.success, res.message,
                     cov_tau, f_tau)


# ----------------------------------------------------------------------------- power law


def fit_power_law(x: ArrayLike, y: ArrayLike, y_err: ArrayLike | None = None) -> FitResult:
    """Fit ``y = A x^beta`` by weighted linear least squares of ``ln y`` on ``ln x``.

    Parameters
    ----------
    x, y
        Positive abscissae (``t_w``) and values (``tau``); non-positive ones are dropped.
    y_err
        Standard errors of ``y`` (relative errors ``y_err / y`` weight the log fit).

    Returns
    -------
    FitResult
        Parameters ``ln_A`` and ``beta`` with 95 % intervals (Student t, n - 2 dof).
    """
    x = np.asarray(x, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    keep = (x > 0) & (y > 0) & np.isfinite(x) & np.isfinite(y)
    s = None
    if y_err is not None:
        e = np.asarray(y_err, dtype=float).ravel()
        keep &= np.isfinite(e) & (e > 0)
        s = e[keep] / y[keep]
    lx, ly = np.log(x[keep]), np.log(y[keep])
    if len(lx) < 3:
        raise InputError("power_law.n_points", len(lx), ">= 3 positive points")
    if np.ptp(lx) == 0:
        raise InputError("power_law.x", float(np.exp(lx[0])), "at least two distinct values")
    w = np.ones_like(ly) if s is None else 1.0 / s**2
    A = np.vstack([np.ones_like(lx), lx]).T
    Aw = A * np.sqrt(w)[:, None]
    coef, *_ = np.linalg.lstsq(Aw, ly * np.sqrt(w), rcond=None)
    pcov = np.linalg.inv(Aw.T @ Aw)

    def f_lin(lxx, ln_a, beta):
        return ln_a + beta * lxx

    res = _finish("power_law", ("ln_A", "beta"), f_lin, lx, ly, s, coef, pcov)

    def f_pow(xx, ln_a, beta):
        return np.exp(ln_a) * np.power(xx, beta)

    res._f = f_pow
    return res


# ----------------------------------------------------------------------------- compaction


def knight_law(n: ArrayLike, phi_f: float, dphi: float, B: float, n0: float) -> NDArray:
    """Inverse-logarithmic compaction ``phi_f - dphi / (1 + B ln(1 + n/n0))``."""
    n = np.asarray(n, dtype=float)
    return phi_f - dphi / (1.0 + B * np.log1p(np.clip(n, 0, None) / n0))


def compaction_stretched(n: ArrayLike, phi_f: float, phi_0: float, n0: float, b: float
                         ) -> NDArray:
    """Stretched-exponential compaction ``phi_f - (phi_f - phi_0) exp(-(n/n0)^b)``."""
    n = np.asarray(n, dtype=float)
    return phi_f - (phi_f - phi_0) * np.exp(-np.power(np.clip(n, 0, None) / n0, b))


def _multistart(f: Callable, names: Sequence[str], model: str, n: NDArray, phi: NDArray,
                s: NDArray | None, starts: list[list[float]], bounds) -> FitResult:
    from scipy.optimize import curve_fit

    best = None
    for p0 in starts:
        p0 = np.clip(p0, np.asarray(bounds[0]) + 1e-12, np.asarray(bounds[1]) - 1e-12)
        try:
            popt, pcov = curve_fit(f, n, phi, p0=p0, sigma=s, absolute_sigma=s is not None,
                                   bounds=bounds, max_nfev=20000)
        except (RuntimeError, ValueError):
            continue
        r = _finish(model, names, f, n, phi, s, popt, pcov)
        lo, hi = np.asarray(bounds[0], float), np.asarray(bounds[1], float)
        # Within 1e-4 of a bound, relative to the bound itself (bounds span decades for n0).
        at = [nm for nm, v, a, b in zip(names, popt, lo, hi, strict=True)
              if v - a <= 1e-4 * max(abs(a), 1e-12) or b - v <= 1e-4 * max(abs(b), 1e-12)]
        if at:
            # A law whose asymptote runs into its physical bound is not supported by the data.
            r.success = False
            r.message = f"{', '.join(at)} at the bound of the fit: the curve does not settle"
        if best is None or r.chi2 < best.chi2:
            best = r
    if best is None:
        nan = np.full(len(names), np.nan)
        return FitResult(model, tuple(names), nan, nan, {k: (np.nan, np.nan) for k in names},
                         float("nan"), len(n) - len(names), float("nan"), float("nan"), len(n),
                         False, "no start converged", None, f)
    return best


def fit_knight(n: ArrayLike, phi: ArrayLike, phi_err: ArrayLike | None = None) -> FitResult:
    """Fit Knight's inverse-logarithmic law to a compaction curve ``phi(n)``.

    ``B`` and ``n0`` are strongly correlated on short curves; several starting values of
    ``n0`` (1 to 1e3 taps) are tried and the lowest chi-square is kept.
    """
    n, phi, s = _clean(n, phi, phi_err, "phi", need=MIN_COMPACTION_POINTS)
    span = max(float(np.ptp(phi)), 1e-6)
    phi0, phimax = float(phi[np.argmin(n)]), float(phi.max())
    starts = [[phimax + 0.5 * span, phimax + 0.5 * span - phi0, B0, n00]
              for n00 in (1.0, 10.0, 100.0, 1000.0) for B0 in (0.1, 1.0)]
    bounds = ([phi.min() - 10 * span, 0.0, 0.0, 1e-3], [PHI_MAX, 1.0, 1e3, 1e7])
    return _multistart(knight_law, ("phi_f", "dphi", "B", "n0"), "knight", n, phi, s, starts,
                       bounds)


def fit_compaction_stretched(n: ArrayLike, phi: ArrayLike, phi_err: ArrayLike | None = None
                             ) -> FitResult:
    """Fit the stretched-exponential compaction law to ``phi(n)``."""
    n, phi, s = _clean(n, phi, phi_err, "phi", need=MIN_COMPACTION_POINTS)
    span = max(float(np.ptp(phi)), 1e-6)
    phi0, phimax = float(phi[np.argmin(n)]), float(phi.max())
    nmax = max(float(n.max()), 1.0)
    starts = [[phimax + 0.1 * span, phi0, n00, b0]
              for n00 in (0.1 * nmax, nmax, 10 * nmax) for b0 in (0.5, 1.0)]
    bounds = ([phi.min() - span, phi.min() - 10 * span, 1e-3, 0.05], [PHI_MAX, PHI_MAX, 1e9, 3.0])
    return _multistart(compaction_stretched, ("phi_f", "phi_0", "n0", "b"), "stretched", n, phi,
                       s, starts, bounds)


# ----------------------------------------------------------------------------- combining


def weighted_mean(values: ArrayLike, errors: ArrayLike) -> dict[str, float]:
    """Inverse-variance mean of several estimates with a 95 % interval.

    The error is the larger of the internal one (from the individual errors) and the
    external one (from their scatter), so that a drift of ``alpha`` with ``t_w`` widens the
    interval instead of hiding behind small per-fit errors.
    """
    v = np.asarray(values, dtype=float)
    e = np.asarray(errors, dtype=float)
    ok = np.isfinite(v) & np.isfinite(e) & (e > 0)
    v, e = v[ok], e[ok]
    if len(v) == 0:
        raise InputError("weighted_mean.n", 0, ">= 1 finite estimate")
    w = 1 / e**2
    m = float(np.sum(w * v) / np.sum(w))
    internal = float(np.sqrt(1 / np.sum(w)))
    external = (float(np.sqrt(np.sum(w * (v - m) ** 2) / ((len(v) - 1) * np.sum(w))))
                if len(v) > 1 else 0.0)
    err = max(internal, external)
    q = t_quantile(len(v) - 1)
    return {"value": m, "err": err, "ci95": [m - q * err, m + q * err],
            "spread": float(np.std(v, ddof=1)) if len(v) > 1 else 0.0, "n": len(v)}
