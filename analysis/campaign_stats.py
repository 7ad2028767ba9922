"""The statistics of a campaign's cells: over packs, paired between cells, pooled tau-F laws.

Physics on arrays only (no file). A cell's number is a mean over its packs with the
pack-to-pack standard error (:mod:`taplab.analysis.replica_stats`); a knob's effect is the
mean of the differences pack K of the knob's cell minus pack K of its base cell, which share
their compacted pack, with the sem of those differences; the trap model's link tau ~ 1/F is
tested by one exponent fitted over every pack of a cell at once, each pack with its own
prefactor.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from taplab.analysis import replica_stats as rs
from taplab.analysis.model_compare import MIN_LN_F_RANGE, smoothed_F


def mean_after(t_w: ArrayLike, values: ArrayLike, t_min: float) -> float | None:
    """Mean of ``values`` over the taps with ``t_w >= t_min`` (``None`` without any)."""
    t = np.asarray(t_w, float)
    v = np.asarray(values, float)
    ok = (t >= t_min) & np.isfinite(v)
    return float(v[ok].mean()) if ok.any() else None


def paired(knob: dict[int, float | None], base: dict[int, float | None]
           ) -> dict[str, float | int | list | None]:
    """Mean and sem of ``knob[k] - base[k]`` over the packs ``k`` that have both.

    ``ci95`` is the Student-t interval of the mean difference (:func:`t_interval`: with three
    pairs it is ±4.30 sem, with four ±3.18), and ``resolved`` whether it excludes 0: whether
    the knob's effect stands out of the packs' chaos (None below two pairs).
    """
    packs = sorted(set(knob) & set(base))
    s = rs.paired_difference([knob[k] for k in packs], [base[k] for k in packs])
    per = {k: (None if knob[k] is None or base[k] is None else knob[k] - base[k])
           for k in packs}
    ci = t_interval(s)
    return {"mean": s.mean, "sem": s.sem, "n": s.n, "per_pack": per, "ci95": ci,
            "resolved": None if ci is None else bool(ci[0] > 0 or ci[1] < 0)}


@dataclass(frozen=True)
class PooledPowerLaw:
    """``tau = C_pack F^-gamma`` over several packs: one exponent, one prefactor per pack.

    ``gamma`` and ``gamma_err`` are the pooled weighted fit's (its error only sees the scatter
    within the packs); ``per_pack`` are the packs' own exponents, whose mean and Student-t
    interval (:func:`t_interval`) carry the pack-to-pack scatter. ``holds`` is read from the
    latter: whether 1 lies in it.
    """

    gamma: float | None
    gamma_err: float | None
    n_points: int
    n_packs: int
    reduced_chi2: float | None
    ln_F_range: float | None
    message: str | None = None
    per_pack: tuple[float | None, ...] = ()

    @property
    def ci95(self) -> list[float] | None:
        if self.gamma is None or self.gamma_err is None:
            return None
        return [self.gamma - 1.96 * self.gamma_err, self.gamma + 1.96 * self.gamma_err]

    def as_dict(self) -> dict:
        spread = rs.spread(list(self.per_pack))
        packs_ci = t_interval(spread)
        weak = self.ln_F_range is None or self.ln_F_range < MIN_LN_F_RANGE
        return {"gamma": self.gamma, "gamma_err": self.gamma_err, "gamma_ci95": self.ci95,
                "gamma_per_pack": list(self.per_pack), "gamma_packs_mean": spread.mean,
                "gamma_packs_sem": spread.sem, "gamma_packs_ci95": packs_ci,
                # with F changing by less than the one-pack test's factor, tau = const and
                # tau ~ 1/F cannot be told apart; one pack has no pack-to-pack scatter
                "holds": None if packs_ci is None or weak
                else bool(packs_ci[0] <= 1 <= packs_ci[1]),
                "n_points": self.n_points, "n_packs": self.n_packs,
                "reduced_chi2": self.reduced_chi2, "ln_F_range": self.ln_F_range,
                "message": self.message}


def t_interval(s: rs.Spread, level: float = 0.95) -> list[float] | None:
    """``mean ± t sem``: the Student-t interval of a mean over ``s.n`` packs (None below 2)."""
    from scipy import stats

    if s.mean is None or s.sem is None or s.n < 2:
        return None
    half = float(stats.t.ppf(0.5 + level / 2, s.n - 1)) * s.sem
    return [s.mean - half, s.mean + half]


def _fit(x: np.ndarray, y: np.ndarray, w: np.ndarray, g: np.ndarray, groups: int
         ) -> tuple[float, float, float] | None:
    """Weighted least squares of ``y = c_g - gamma x``: (gamma, its error, reduced chi2),
    the error scaled by sqrt(reduced chi2) when that exceeds 1; None without a lever arm."""
    n = x.size
    dof = n - groups - 1
    if dof < 1:
        return None
    A = np.zeros((n, groups + 1))
    A[np.arange(n), g.astype(int)] = 1.0
    A[:, -1] = -x
    sw = np.sqrt(w)
    if np.linalg.matrix_rank(A * sw[:, None]) < groups + 1:
        return None
    coef, *_ = np.linalg.lstsq(A * sw[:, None], y * sw, rcond=None)
    resid = (y - A @ coef) * sw
    chi2 = float(resid @ resid) / dof
    cov = np.linalg.inv((A * w[:, None]).T @ A)
    return float(coef[-1]), math.sqrt(max(cov[-1, -1], 0.0) * max(1.0, chi2)), chi2


def tau_vs_F_pooled(packs: Sequence[tuple[ArrayLike, ArrayLike, ArrayLike, ArrayLike,
                                          ArrayLike]]) -> PooledPowerLaw:
    """Fit ``ln tau = c_p - gamma ln F(t_w)`` over packs at once, and each pack alone.

    Parameters
    ----------
    packs
        Per pack ``(t_w, tau, tau_err, F_t_w, F)``: its tau(t_w) and its yield fraction per
        tap (F is smoothed over a log-window around each t_w,
        :func:`taplab.analysis.model_compare.smoothed_F`, as the one-pack test does).

    The trap model's reading of the speckle (tau proportional to the time between yields)
    predicts ``gamma = 1``. Each pack has its own prefactor (the probe, its size, its
    decorrelation length), so only how tau and F change together within a pack enters
    ``gamma``. The pooled error is the weighted fit's, scaled by sqrt(reduced chi2) when that
    exceeds 1; it ignores how the exponent differs between packs, which ``per_pack`` shows.
    """
    xs, ys, ws = [], [], []
    for tw, tau, tau_err, F_tw, F in packs:
        tw = np.asarray(tw, float)
        tau = np.asarray(tau, float)
        err = np.asarray(tau_err, float)
        Fs = smoothed_F(F_tw, F, tw) if tw.size else np.zeros(0)
        ok = (tw > 0) & np.isfinite(tau) & (tau > 0) & np.isfinite(Fs) & (Fs > 0) \
            & np.isfinite(err) & (err > 0)
        if ok.sum() < 2:
            continue
        xs.append(np.log(Fs[ok]))
        ys.append(np.log(tau[ok]))
        ws.append((tau[ok] / err[ok]) ** 2)  # 1 / var(ln tau)
    n_packs = len(xs)
    if n_packs == 0:
        return PooledPowerLaw(None, None, 0, 0, None, None,
                              "no pack with two t_w holding tau and F > 0")
    own = []
    for x1, y1, w1 in zip(xs, ys, ws, strict=True):
        r = _fit(x1, y1, w1, np.zeros(x1.size), 1) if np.ptp(x1) > 1e-9 else None
        own.append(None if r is None else r[0])
    x, y, w = (np.concatenate(v) for v in (xs, ys, ws))
    g = np.concatenate([np.full(v.size, k) for k, v in enumerate(xs)])
    n = x.size
    spread_lnF = float(max(np.ptp(v) for v in xs))
    if n - n_packs - 1 < 1:
        return PooledPowerLaw(None, None, n, n_packs, None, spread_lnF,
                              f"{n} points over {n_packs} packs: too few for an exponent "
                              "beside each pack's prefactor", tuple(own))
    fit = _fit(x, y, w, g, n_packs) if spread_lnF > 1e-9 else None
    if fit is None:
        return PooledPowerLaw(None, None, n, n_packs, None, spread_lnF,
                              "F does not vary within the packs: no exponent", tuple(own))
    message = None
    if spread_lnF < MIN_LN_F_RANGE:
        message = (f"F varies by a factor {math.exp(spread_lnF):.2f} at most within a pack "
                   f"(< {math.exp(MIN_LN_F_RANGE):.0f}): a weak lever arm")
    return PooledPowerLaw(fit[0], fit[1], n, n_packs, fit[2], spread_lnF, message, tuple(own))
