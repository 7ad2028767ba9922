"""Fitting the paper's trap model to an observed yield-fraction curve ``F(t)``.

The free parameter is ``x = dsigma / (mu sigma0)`` (the model depends on the forces only
through it), optionally with a time scale ``t0``: one model time unit is ``t0`` observed
units, so the observed rate is :math:`F_{model}(t/t_0)/t_0`. In the taps clock a non-integer
``t / t0`` uses the analytic continuation :math:`(1+\\lambda)^{t}` of the per-tap map.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from taplab.analysis.trap.model import AccuracyWarning, TrapModel
from taplab.analysis.trap.solution import yield_of
from taplab.analysis.trap.spectral import CLOCKS
from taplab.workflow.errors import InputError

X_BOUNDS = (1e-3, 1e2)


@dataclass
class YieldFit:
    """Best values, standard errors and goodness of fit.

    Attributes
    ----------
    x, x_err
        ``dsigma / (mu sigma0)`` and its standard error.
    t0, t0_err
        Time scale (1 and 0 unless fitted).
    chi2, dof, chi2_dof
        Chi-square (of ``(F_model - F_obs) / F_err``, or of ``ln(F_model / F_obs)`` when no
        errors are given), degrees of freedom and their ratio.
    """

    clock: str
    x: float
    x_err: float
    t0: float
    t0_err: float
    chi2: float
    dof: int
    chi2_dof: float
    success: bool
    message: str
    weighted: bool
    cov_log: np.ndarray = field(repr=False)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready mapping."""
        return {"clock": self.clock, "dsigma_over_sigma0": self.x,
                "dsigma_over_sigma0_err": self.x_err, "t0": self.t0, "t0_err": self.t0_err,
                "chi2": self.chi2, "dof": self.dof, "chi2_dof": self.chi2_dof,
                "success": self.success, "message": self.message, "weighted": self.weighted}


def model_curve(x: float, t: np.ndarray, clock: str, t0: float = 1.0) -> np.ndarray:
    """The paper's ``F`` at observed times ``t`` for ``x`` and time scale ``t0``."""
    model = TrapModel(x, 1.0, 1.0)
    tm = np.asarray(t, float) / t0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AccuracyWarning)
        # one resolution (error ~1e-8, far below any data) and real model times
        state = model.state(max(1.0, float(tm.max())), 0)
        return yield_of(state, tm, clock) / t0


def fit_yield_curve(t: ArrayLike, F_obs: ArrayLike, F_err: ArrayLike | None = None,
                    clock: str = "taps", fit_timescale: bool = False) -> YieldFit:
    """Fit ``x = dsigma / (mu sigma0)`` (and optionally ``t0``) to an observed ``F(t)``.

    Parameters
    ----------
    t, F_obs
        Observation times (taps after the start) and yield fractions (> 0).
    F_err
        Standard errors of ``F_obs``; without them the fit is on ``ln F`` with unit weights
        and the standard errors are scaled by ``sqrt(chi2/dof)``.
    clock
        ``"taps"`` or ``"continuous"``.
    fit_timescale
        Also fit ``t0`` (model time = ``t / t0``).

    Returns
    -------
    YieldFit
    """
    from scipy.optimize import least_squares

    if clock not in CLOCKS:
        raise InputError("clock", clock, "one of " + ", ".join(CLOCKS))
    t = np.asarray(t, float)
    F_obs = np.asarray(F_obs, float)
    if t.ndim != 1 or t.shape != F_obs.shape or t.size < 2 + int(fit_timescale):
        raise InputError("t, F_obs", f"shapes {t.shape}, {F_obs.shape}",
                         "two 1-D arrays of equal length, more points than parameters")
    if np.any(~np.isfinite(t)) or np.any(t < 0) or np.any(np.diff(t) < 0):
        raise InputError("t", "values", "finite, >= 0 and increasing")
    weighted = F_err is not None
    # a tap without any yield is a valid observation when errors are given (linear
    # residuals); the unweighted fit is on ln F and needs F > 0
    floor_ok = (F_obs >= 0) if weighted else (F_obs > 0)
    if np.any(~np.isfinite(F_obs)) or not np.all(floor_ok) or np.any(F_obs > 1):
        raise InputError("F_obs", "values", "yield fractions in [0, 1] (> 0 without F_err)")
    if weighted:
        F_err = np.asarray(F_err, float)
        if F_err.shape != F_obs.shape or np.any(~(F_err > 0)):
            raise InputError("F_err", "values", "one standard error > 0 per point")

    def resid(q: np.ndarray) -> np.ndarray:
        x, t0 = math.exp(q[0]), (math.exp(q[1]) if fit_timescale else 1.0)
        Fm = np.maximum(model_curve(x, t, clock, t0), 1e-300)
        return (Fm - F_obs) / F_err if weighted else np.log(Fm / F_obs)

    # a coarse scan first: the curve changes character across the glass transition x = 1
    scan = np.linspace(math.log(X_BOUNDS[0]), math.log(X_BOUNDS[1]), 16)
    costs = [np.sum(resid(np.array([v, 0.0])) ** 2) for v in scan]
    start = [scan[int(np.argmin(costs))]] + ([0.0] if fit_timescale else [])
    lo = [math.log(X_BOUNDS[0])] + ([-20.0] if fit_timescale else [])
    hi = [math.log(X_BOUNDS[1])] + ([20.0] if fit_timescale else [])
    res = least_squares(resid, start, bounds=(lo, hi), x_scale=1.0, diff_step=1e-6,
                        xtol=1e-12, ftol=1e-12, gtol=1e-12)
    chi2 = float(np.sum(res.fun ** 2))
    dof = int(t.size - len(start))
    chi2_dof = chi2 / dof if dof > 0 else float("nan")
    try:
        cov = np.linalg.inv(res.jac.T @ res.jac)
    except np.linalg.LinAlgError:
        cov = np.full((len(start), len(start)), np.inf)
    if not weighted and dof > 0:
        cov = cov * chi2_dof
    x = math.exp(res.x[0])
    t0 = math.exp(res.x[1]) if fit_timescale else 1.0
    sd = np.sqrt(np.maximum(np.diag(cov), 0.0))
    return YieldFit(clock=clock, x=x, x_err=x * float(sd[0]), t0=t0,
                    t0_err=t0 * float(sd[1]) if fit_timescale else 0.0, chi2=chi2, dof=dof,
                    chi2_dof=chi2_dof, success=bool(res.success), message=str(res.message),
                    weighted=weighted, cov_log=cov)
