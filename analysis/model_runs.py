"""The trap model run on the DEM's measured inputs, fitted to its yield fractions, and scored.

Inputs are :class:`taplab.analysis.model_compare.DEMContacts` (see that module for the
hypothesis tests and the units): forces in newtons, ``t_w`` in taps, ``x = dsigma /
(mu sigma0)`` in the paper's convention.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from taplab.analysis import fits
from taplab.analysis.model_compare import TAPS, DEMContacts, smoothed_F
from taplab.analysis.numerics import hessian
from taplab.analysis.trap import model as trap_model
from taplab.workflow.errors import InputError


@dataclass
class ModelScore:
    """How a model's ``F(t_w)`` compares with the DEM's.

    Attributes
    ----------
    F_model
        Model yield fraction at the DEM's ``tw``.
    chi2, dof
        Binomial deviance of the DEM's yield counts against the model (a chi-square for
        large counts) and its degrees of freedom.
    rms_log
        Rms of ``ln(F_dem_smoothed / F_model)`` over the log-spaced ``t_w`` (a scale-free
        distance: 0.1 is a 10 % typical mismatch).
    params
        Parameters used (fitted or measured).
    """

    name: str
    tw: NDArray[np.float64]
    F_model: NDArray[np.float64]
    chi2: float
    dof: int
    rms_log: float
    params: dict = field(default_factory=dict)
    force_tw: NDArray | None = None
    force_density: NDArray | None = None  # model normal-force density on the DEM's bins

    @property
    def reduced_chi2(self) -> float:
        return self.chi2 / self.dof if self.dof > 0 else float("nan")

    def as_dict(self) -> dict:
        return {"name": self.name, "chi2": self.chi2, "dof": self.dof,
                "reduced_chi2": self.reduced_chi2, "rms_log_F": self.rms_log, **self.params}


def binomial_deviance(F: ArrayLike, n: ArrayLike, F_model: ArrayLike) -> NDArray[np.float64]:
    """Per-tap binomial deviance ``-2 ln(L / L_saturated)`` of yield fractions ``F`` on ``n``.

    Minimising its sum is maximum likelihood (unbiased, unlike least squares weighted by the
    data's own errors, which favours taps that happened to yield less); for large counts it
    is the Pearson chi-square, so its sum is read against ``dof`` the same way.
    """
    F = np.clip(np.asarray(F, float), 0.0, 1.0)
    n = np.asarray(n, float)
    Fm = np.clip(np.asarray(F_model, float), 1e-300, 1 - 1e-15)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(F > 0, F * np.log(F / Fm), 0.0)
        b = np.where(F < 1, (1 - F) * np.log((1 - F) / (1 - Fm)), 0.0)
    return 2.0 * n * (a + b)


def _score(name: str, c: DEMContacts, F_model: NDArray, n_params: int, params: dict
           ) -> ModelScore:
    Fm = np.clip(np.asarray(F_model, float), 1e-300, 1.0)
    chi2 = float(np.sum(binomial_deviance(c.F, c.n_contacts, Fm)))
    grid = np.unique(np.round(np.logspace(0, np.log10(max(c.tw.max(), 1)), 12)))
    # Both sides averaged over the same log-windows: F is convex in t_w, so a window mean
    # compared with a point value would show a bias of several percent that is not a misfit.
    Fs = smoothed_F(c.tw, c.F, grid)
    Fg = smoothed_F(c.tw, Fm, grid)
    ok = np.isfinite(Fs) & (Fs > 0) & (Fg > 0)
    rms = float(np.sqrt(np.mean(np.log(Fs[ok] / Fg[ok]) ** 2))) if ok.any() else float("nan")
    return ModelScore(name, c.tw, Fm, chi2, len(c.F) - n_params, rms, params)


def predict_parameter_free(c: DEMContacts, clock: str = TAPS) -> ModelScore:
    """Run the trap model on the measured ``omega(u)`` and ``rho_rej(u)``; no free parameter.

    ``omega`` is the measured yield fraction of each populated depth bin; a bin where no
    contact slid gets the Jeffreys estimate ``(k + 1/2) / (n + 1)`` instead of zero (the
    solver needs ``omega > 0``; that estimate lies inside the 95 % interval). The solver
    interpolates ``ln omega`` linearly between bin centres and holds it beyond the end bins.
    ``rho_rej`` and the initial depth density are the measured histograms. The model's
    ``F(t)`` is scored against the DEM's ``F(t_w)``.
    """
    if not c.has_depths:
        raise InputError("contacts.depth_edges", None, "measured yield statistics per depth")
    tm = trap_model
    u = c.depth
    with np.errstate(invalid="ignore", divide="ignore"):
        om = np.where(c.n_yielded > 0, c.n_yielded / c.n_in_bin,
                      (c.n_yielded + 0.5) / (c.n_in_bin + 1))
    om = np.where(c.n_in_bin > 0, om, np.nan)
    good = np.isfinite(om)
    if good.sum() < 2:
        raise InputError("contacts.n_in_bin", int(good.sum()), ">= 2 populated depth bins")
    # Tables on the bin centres plus the two ends, in units of sigma0 as the solver expects;
    # the solver interpolates densities linearly, so normalising their trapezoid integral
    # makes them exact probability densities of its own interpolant.
    u0 = c.depth_edges / c.sigma0
    uc = u / c.sigma0
    nodes = np.concatenate([[u0[0]], uc[good], [u0[-1]]])
    om_n = np.concatenate([[om[good][0]], om[good], [om[good][-1]]])
    om_n = np.clip(om_n, 1e-300, 1.0)

    def density(rho):
        r = np.interp(nodes, uc, np.asarray(rho, float) * c.sigma0)
        area = np.trapezoid(r, nodes)
        if not area > 0:
            raise InputError("contacts.rho_rej", "zero", "a density with positive mass")
        return r / area

    rej = density(c.rho_rej)
    init = density(c.rho_initial) if c.rho_initial is not None else None
    model = tm.TrapModel.from_depth_table(nodes, om_n, rej, init)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tm.AccuracyWarning)
        F = model.solve(_solver_times(c.tw, clock), clock=clock).F
    return _score("parameter_free", c, F, 0, {"clock": clock})


def _solver_times(tw: NDArray, clock: str, taps_per_unit: float = 1.0) -> NDArray:
    """Model times of the DEM's taps ``tw`` (``F[i]``: yield at tap ``tw[i] + 1``).

    Taps clock: the model's ``F[n]`` is the yield at tap ``n + 1`` already, so ``t = tw``.
    Continuous clock: a tap spans one unit (``taps_per_unit`` taps per unit if fitted) and
    its yield is the rate at the middle of it.
    """
    tw = np.asarray(tw, float)
    if clock == TAPS:
        return tw
    return (tw + 0.5) / taps_per_unit


def _paper_F(x: float, times: NDArray, clock: str) -> NDArray:
    """The paper's model at ``x = dsigma / (mu sigma0)``: with ``sigma_t -> sigma_t / mu`` it
    is the mu = 1 model with ``dsigma = x`` in units of ``sigma0``."""
    tm = trap_model
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tm.AccuracyWarning)
        return tm.TrapModel(x, 1.0, 1.0).solve(times, clock=clock).F


def fit_paper_model(c: DEMContacts, clock: str = TAPS, fit_time_scale: bool = False,
                    F_of: Callable[[float, NDArray, str], NDArray] | None = None) -> ModelScore:
    """Fit the paper's forms to the DEM's ``F(t_w)``.

    Free parameters: ``x = dsigma / (mu sigma0)`` and, if ``fit_time_scale``, the number of
    taps per model time unit ``s`` (model time ``t = t_w / s``). The binomial deviance of the
    per-tap yield counts (:func:`binomial_deviance`) is minimised over ``ln x`` (and ``ln s``):
    maximum likelihood. The 1-sigma error of ``x`` comes from its curvature, scaled by the
    deviance per degree of freedom when that exceeds one (over-dispersed yields: taps are not
    independent draws when avalanches of slips happen).

    Parameters
    ----------
    F_of
        ``F_of(x, times, clock)`` giving the model yield fraction; default the trap-model
        module's paper curve.
    """
    from scipy.optimize import minimize, minimize_scalar

    if fit_time_scale and clock == TAPS:
        raise InputError("fit_time_scale", True, "only with clock='continuous' (a tap is a "
                         "whole step of the taps clock)")
    F_of = F_of or _paper_F

    def chi2(params):
        ln_x = params[0]
        s = np.exp(params[1]) if fit_time_scale else 1.0
        Fm = F_of(float(np.exp(ln_x)), _solver_times(c.tw, clock, s), clock)
        return float(np.sum(binomial_deviance(c.F, c.n_contacts, Fm)))

    # Coarse scan in ln x first: chi2 is far from quadratic across the glass transition.
    scan = np.linspace(np.log(1e-3), np.log(10.0), 17)
    vals = [chi2([v, 0.0]) for v in scan]
    i0 = int(np.argmin(vals))
    best0 = float(scan[i0])
    lo_b, hi_b = float(scan[max(i0 - 1, 0)]), float(scan[min(i0 + 1, len(scan) - 1)])
    if fit_time_scale:
        r = minimize(chi2, [best0, 0.0], method="Nelder-Mead",
                     options={"xatol": 1e-6, "fatol": 1e-8, "maxiter": 2000})
        p = r.x
    else:
        r = minimize_scalar(lambda v: chi2([v]), bounds=(lo_b, hi_b), method="bounded",
                            options={"xatol": 1e-4})
        p = np.array([r.x])
    n_par = len(p)
    c2 = chi2(p)
    dof = len(c.F) - n_par
    infl = max(1.0, c2 / dof) if dof > 0 else 1.0
    # Numerical curvature of chi2 in ln x (with the time scale profiled out if free).
    h = 1e-3
    if fit_time_scale:
        H = hessian(chi2, p, h)
        try:
            cov = 2 * np.linalg.inv(H) * infl
        except np.linalg.LinAlgError:
            cov = np.full((2, 2), np.inf)
        var_lnx = cov[0, 0]
    else:
        d2 = (chi2(p + h) - 2 * c2 + chi2(p - h)) / (h * h)
        var_lnx = 2 / d2 * infl if d2 > 0 else np.inf
    x = float(np.exp(p[0]))
    e = float(np.sqrt(var_lnx)) if np.isfinite(var_lnx) and var_lnx > 0 else float("inf")
    q = fits.t_quantile(max(dof, 1))
    params = {
        "clock": clock,
        "dsigma_over_sigma0": x,
        "dsigma_over_sigma0_err": x * e,
        "dsigma_over_sigma0_ci95": [x * np.exp(-q * e), x * np.exp(q * e)],
        "dsigma_N": x * c.mu * c.sigma0,
        "taps_per_model_time": float(np.exp(p[1])) if fit_time_scale else 1.0,
        "time_scale_free": bool(fit_time_scale),
    }
    s = params["taps_per_model_time"]
    F_model = F_of(x, _solver_times(c.tw, clock, s), clock)
    return _score("paper_fit", c, F_model, n_par, params)


def first_tap_check(c: DEMContacts, x: float, clock: str = TAPS) -> dict:
    """The model's yield at the DEM's earliest measured tap against the DEM's.

    When that is the stage's first tap (``t_w = 0``) the model's side is the paper's exact
    first-tap yield ``x ln(1 + 1/x)``. A log schedule may keep no state before the first tap:
    the earliest measured tap is then a later one, and the model is solved there (comparing
    it with the first-tap formula would set a tap of an aged pack against a fresh one).
    """
    i = int(np.argmin(c.tw))
    tw0 = float(c.tw[i])
    if tw0 == 0:
        F0 = x * np.log1p(1 / x)
    else:
        F0 = float(_paper_F(x, _solver_times(np.array([tw0]), clock), clock)[0])
    return {"t_w": tw0, "F_first_model": float(F0), "F_first_dem": float(c.F[i]),
            "F_first_dem_err": float(c.F_err[i])}


def force_distributions(c: DEMContacts, x: float, clock: str = TAPS) -> dict:
    """The paper model's normal-force density at the DEM's ``t_w``, on the DEM's bins.

    Forces are in units of ``sigma0`` on both sides (the model's ``P_rej`` has mean normal
    force ``sigma0``). Each DEM histogram is scored by the Pearson chi-square of its counts
    against the model's bin masses (density at bin centres times width, 6-point Gauss per bin)
    and by the shift of the mean normal force, the aging signature of Fig. 4 (weak contacts
    depleted, the distribution moves right).

    Returns
    -------
    dict
        ``{"t_w": [...], "density": [[...]], "chi2": [...], "dof": [...],
        "mean_model": [...], "mean_dem": [...]}``, densities in 1/sigma0.
    """
    if c.force_counts is None or c.force_edges is None or c.force_tw is None:
        raise InputError("contacts.force_counts", None, "normal-force histograms per t_w")
    tm = trap_model
    e = np.asarray(c.force_edges, float) / c.sigma0
    xg, wg = np.polynomial.legendre.leggauss(6)
    pts = (0.5 * (e[1:] + e[:-1])[:, None] + 0.5 * np.diff(e)[:, None] * xg[None, :])
    wts = 0.5 * np.diff(e)[:, None] * wg[None, :]
    tws = np.asarray(c.force_tw, float)
    order = np.argsort(tws)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tm.AccuracyWarning)
        sol = tm.TrapModel(x, 1.0, 1.0).solve(_solver_times(tws[order], clock), clock=clock)
        out: dict = {"t_w": [], "density": [], "chi2": [], "dof": [], "mean_model": [],
                     "mean_dem": []}
        ctr = 0.5 * (e[1:] + e[:-1])
        for i in order:
            t = float(_solver_times(np.array([tws[i]]), clock)[0])
            dens = sol.normal_distribution(pts.ravel(), t).reshape(pts.shape)
            mass = np.sum(dens * wts, axis=1)
            cnt = np.asarray(c.force_counts[i], float)
            n = cnt.sum()
            expct = n * mass / max(mass.sum(), 1e-300)
            m = expct > 5  # Pearson's rule of thumb for the chi-square approximation
            out["t_w"].append(float(tws[i]))
            out["density"].append((mass / np.diff(e)).tolist())
            out["chi2"].append(float(np.sum((cnt[m] - expct[m]) ** 2 / expct[m])))
            out["dof"].append(int(m.sum()) - 1)
            out["mean_model"].append(float(np.sum(ctr * mass) / max(mass.sum(), 1e-300)))
            out["mean_dem"].append(float(np.sum(ctr * cnt) / max(n, 1)))
    return out


def model_exponents(x: float, tws: ArrayLike = (10, 30, 100, 300, 1000, 3000, 10000),
                    clock: str = TAPS, n_lags: int = 40) -> dict:
    """``alpha`` and ``beta`` of the trap model itself, read as the paper reads its speckle.

    In the intermittent-rearrangement picture of DWS each yield decorrelates the light its
    neighbourhood scatters, so the model's analogue of ``g(t_w, t)`` is the fraction of
    contacts that have not yielded between ``t_w`` and ``t_w + t``. That curve is fitted by
    a stretched exponential per ``t_w`` and its ``tau`` by a power law, exactly as the DEM's
    synthetic speckle is.

    Returns
    -------
    dict
        ``x``, ``clock``, per ``t_w`` the fitted ``tau`` and ``alpha``, the power law's
        ``beta`` with its 95 % interval and the mean ``alpha``.
    """
    tm = trap_model
    tws = np.asarray(tws, float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", tm.AccuracyWarning)
        sol = tm.TrapModel(x, 1.0, 1.0).solve(_solver_times(tws, clock), clock=clock)
        taus, alphas, errs, aerrs = [], [], [], []
        for tw in tws:
            t0 = float(_solver_times(np.array([tw]), clock)[0]) if clock != TAPS else tw
            lags = np.unique(np.round(np.geomspace(1, 100 * max(tw, 1), n_lags)))
            c = sol.not_yielded(t0, lags)
            r = fits.fit_stretched_exponential(lags, c)
            taus.append(r["tau"])
            alphas.append(r["alpha"])
            errs.append(r.error("tau"))
            aerrs.append(r.error("alpha"))
    pl = fits.fit_power_law(tws, taus)
    return {"x": x, "clock": clock, "t_w": tws.tolist(), "tau": taus, "alpha": alphas,
            "beta": pl["beta"], "beta_ci95": list(pl.ci["beta"]),
            "alpha_mean": float(np.mean(alphas)), "alpha_range": [min(alphas), max(alphas)]}
