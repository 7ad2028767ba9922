"""The mean-field trap model of the paper confronted with the DEM.

Inputs are what the contact analysis measures on the rest states of the probing stage
(:class:`DEMContacts`): the yield fraction of each gentle tap, the yield probability of a
contact as a function of its trap depth ``u = mu sigma_n - |sigma_t|`` with binomial
confidence intervals, the depth distribution of rejuvenated contacts, the normal-force
histograms at a few ``t_w`` and the mean normal force ``sigma0``.

Three things are done with them:

* the model's hypotheses are tested on the DEM (:func:`check_exponential_yield`,
  :func:`check_uniform_tangential`, :func:`check_tau_tracks_inverse_F`);
* the model is run on the measured ``omega(u)`` and ``rho_rej(u)`` with no free parameter
  (:func:`predict_parameter_free`);
* the paper's forms are fitted to the DEM's ``F(t_w)`` with ``dsigma / (mu sigma0)`` (and
  optionally the number of model time units per tap) free (:func:`fit_paper_model`).

The model itself is solved by :mod:`taplab.analysis.trap.model`; this module only feeds it and
scores it. Forces are in newtons, ``t_w`` in taps. ``dsigma_over_sigma0`` is reported in the
paper's convention ``x = dsigma / (mu sigma0)``: the paper sets mu = 1, and with mu != 1 the
model maps onto mu = 1 by ``sigma_t -> sigma_t / mu`` (the glass transition stays at x = 1).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from taplab.analysis import fits
from taplab.analysis.numerics import hessian
from taplab.workflow.errors import ConfigError, InputError

CONTINUOUS = "continuous"
TAPS = "taps"
#: tau ~ 1/F is testable only if F changes by at least this factor (ln 2) across the t_w.
MIN_LN_F_RANGE = float(np.log(2.0))


def wilson_interval(k: ArrayLike, n: ArrayLike, z: float = 1.959964) -> tuple[NDArray, NDArray]:
    """95 % Wilson score interval of a binomial proportion ``k / n``.

    Unlike the normal approximation it stays inside [0, 1] and is not empty when ``k = 0``,
    the usual case for deep traps.
    """
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        p = k / n
        den = 1 + z * z / n
        c = (p + z * z / (2 * n)) / den
        h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return np.clip(c - h, 0, 1), np.clip(c + h, 0, 1)


@dataclass
class DEMContacts:
    """What the contact analysis measured, in the units the model needs.

    Attributes
    ----------
    tw
        Gentle taps counted from the start of the probing stage, ``F[i]`` is the fraction of
        contacts that slid during tap ``tw[i] + 1`` (from rest state ``tw[i]``).
    F, n_contacts
        Yield fraction per tap and the number of contacts it was counted on.
    depth_edges
        Edges of the trap-depth bins [N], ``u = mu sigma_n - |sigma_t|``.
    n_in_bin, n_yielded
        Contacts found in each depth bin (summed over rest states) and how many of them slid
        at the next tap.
    rho_rej
        Depth density [1/N] of the contacts created or re-drawn by a tap (rejuvenated).
    rho_initial
        Depth density [1/N] at ``t_w = 0``; default ``rho_rej`` (the paper's start).
    sigma0
        Mean normal force [N] of the pack.
    mu
        Friction coefficient of the DEM.
    rej_ratio
        ``|sigma_t| / (mu sigma_n)`` of the rejuvenated contacts (for the uniformity test).
    force_edges, force_tw, force_counts
        Normal-force histograms: bin edges [N], the ``t_w`` of each and the counts,
        shape (len(force_tw), len(force_edges) - 1).
    """

    tw: NDArray[np.float64]
    F: NDArray[np.float64]
    n_contacts: NDArray[np.float64]
    sigma0: float = 1.0
    mu: float = 1.0
    depth_edges: NDArray[np.float64] | None = None
    n_in_bin: NDArray[np.float64] | None = None
    n_yielded: NDArray[np.float64] | None = None
    rho_rej: NDArray[np.float64] | None = None
    rho_initial: NDArray[np.float64] | None = None
    rej_ratio: NDArray[np.float64] | None = None
    force_edges: NDArray[np.float64] | None = None
    force_tw: NDArray[np.float64] | None = None
    force_counts: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        for name in ("tw", "F", "n_contacts", "depth_edges", "n_in_bin", "n_yielded",
                     "rho_rej", "rho_initial", "rej_ratio", "force_edges", "force_tw",
                     "force_counts"):
            if getattr(self, name) is not None:
                setattr(self, name, np.asarray(getattr(self, name), dtype=float))
        if not (self.tw.shape == self.F.shape == self.n_contacts.shape):
            raise InputError("contacts.F.shape", (self.tw.shape, self.F.shape,
                                                  self.n_contacts.shape), "equal lengths")
        if not self.sigma0 > 0:
            raise InputError("contacts.sigma0", self.sigma0, "> 0 newtons")
        if not self.mu > 0:
            raise InputError("contacts.mu", self.mu, "> 0")
        if self.depth_edges is None:
            return
        nb = len(self.depth_edges) - 1
        for name in ("n_in_bin", "n_yielded", "rho_rej"):
            v = getattr(self, name)
            if v is None or v.shape != (nb,):
                raise InputError(f"contacts.{name}.shape", None if v is None else v.shape,
                                 f"({nb},) = one value per depth bin")
        # Contacts at the Coulomb limit are detected within a mobilisation tolerance of 1e-3
        # (taplab.analysis.contacts), so depths, and the first edge, reach -1e-3 mu sigma0:
        # that is the limit itself, u = 0.
        if -1e-3 * self.mu * self.sigma0 <= self.depth_edges[0] < 0:
            self.depth_edges = self.depth_edges.copy()
            self.depth_edges[0] = 0.0
        if np.any(np.diff(self.depth_edges) <= 0) or self.depth_edges[0] < 0:
            raise InputError("contacts.depth_edges", self.depth_edges[:4].tolist(),
                             "increasing and >= 0")

    @property
    def has_depths(self) -> bool:
        """Whether the per-depth yield statistics were measured."""
        return self.depth_edges is not None

    @property
    def depth(self) -> NDArray[np.float64]:
        """Bin centres [N]."""
        return 0.5 * (self.depth_edges[1:] + self.depth_edges[:-1])

    @property
    def omega(self) -> NDArray[np.float64]:
        """Measured yield probability per tap in each depth bin (nan for empty bins)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(self.n_in_bin > 0, self.n_yielded / self.n_in_bin, np.nan)

    @property
    def F_err(self) -> NDArray[np.float64]:
        """Binomial standard error of ``F``; one pseudo-count keeps ``F = 0`` taps weighted."""
        n = np.maximum(self.n_contacts, 1)
        p = (np.clip(self.F, 0.0, 1.0) * n + 0.5) / (n + 1)
        return np.sqrt(p * (1 - p) / n)


# ---------------------------------------------------------------------- hypothesis tests


def check_exponential_yield(c: DEMContacts, min_count: int = 5) -> dict:
    """Is ``omega_y(u)`` exponential in the trap depth, and with what ``dsigma``?

    Fits ``omega = A exp(-u / dsigma)`` to the binned yield fractions by weighted least
    squares (binomial errors), once with the paper's ``A = 1`` (a contact at the Coulomb limit
    always slides) and once with ``A`` free, on bins holding at least ``min_count`` contacts.
    The Pearson chi-square of the binomial counts against each fit gives its p-value.

    Returns
    -------
    dict
        ``dsigma_N``, ``dsigma_over_sigma0`` (= dsigma / (mu sigma0)) with errors and 95 %
        intervals for both fits, their chi2/dof and p-values, and ``holds``: the A = 1 or
        A-free exponential is not rejected at the 1 % level.
    """
    from scipy.optimize import curve_fit
    from scipy.stats import chi2 as chi2_dist

    if not c.has_depths:
        raise InputError("contacts.depth_edges", None, "measured yield statistics per depth")
    u, n, k = c.depth, c.n_in_bin, c.n_yielded
    m = n >= min_count
    if m.sum() < 3:
        raise InputError("contacts.n_in_bin", int(m.sum()),
                         f">= 3 depth bins with >= {min_count} contacts")
    u, n, k = u[m], n[m], k[m]
    p = k / n
    # Weights from a shrunk proportion so that empty (k = 0) bins still count.
    pt = (k + 0.5) / (n + 1)
    s = np.sqrt(pt * (1 - pt) / n)
    scale = c.mu * c.sigma0
    out: dict = {"n_bins": int(m.sum()), "mu": c.mu, "sigma0_N": c.sigma0}

    def pearson(model):
        model = np.clip(model, 1e-12, 1 - 1e-12)
        return float(np.sum((k - n * model) ** 2 / (n * model * (1 - model))))

    def f1(uu, ln_ds):
        return np.exp(-uu / np.exp(ln_ds))

    def f2(uu, ln_ds, ln_a):
        return np.exp(ln_a - uu / np.exp(ln_ds))

    u_mean = float(np.average(u, weights=n))
    for name, f, p0, bounds in (
        ("fixed_amplitude", f1, [np.log(u_mean)], ([-60], [10])),
        ("free_amplitude", f2, [np.log(u_mean), np.log(max(p.max(), 1e-6))],
         ([-60, -30], [10, 0.0])),
    ):
        try:
            popt, pcov = curve_fit(f, u, p, p0=p0, sigma=s, absolute_sigma=True,
                                   bounds=bounds, max_nfev=10000)
        except (RuntimeError, ValueError) as exc:
            out[name] = {"success": False, "message": str(exc)}
            continue
        ds, e = float(np.exp(popt[0])), float(np.sqrt(max(pcov[0, 0], 0)))
        x2 = pearson(f(u, *popt))
        dof = int(m.sum()) - len(popt)
        q = fits._t_quantile(dof)
        res = {
            "success": True,
            "dsigma_N": ds, "dsigma_ci95_N": [ds * np.exp(-q * e), ds * np.exp(q * e)],
            "dsigma_over_sigma0": ds / scale,
            "dsigma_over_sigma0_err": ds * e / scale,
            "dsigma_over_sigma0_ci95": [ds * np.exp(-q * e) / scale, ds * np.exp(q * e) / scale],
            "chi2": x2, "dof": dof, "reduced_chi2": x2 / dof if dof > 0 else float("nan"),
            "p_value": float(chi2_dist.sf(x2, dof)) if dof > 0 else float("nan"),
        }
        if len(popt) == 2:
            res["amplitude"] = float(np.exp(popt[1]))
        out[name] = res
    ok = [out[k]["p_value"] > 0.01 for k in ("fixed_amplitude", "free_amplitude")
          if out.get(k, {}).get("success")]
    out["holds"] = bool(any(ok))
    return out


def check_uniform_tangential(ratio: ArrayLike) -> dict:
    """Is ``|sigma_t| / (mu sigma_n)`` of rejuvenated contacts uniform on [0, 1]?

    Kolmogorov-Smirnov test against the uniform law. With thousands of contacts the p-value
    rejects any small deviation, so the KS distance ``D`` (0 for perfect agreement; the
    largest gap between the cumulative distributions) and the mean (1/2 if uniform) are
    reported as the effect size; ``holds`` means ``D < 0.1``.
    """
    from scipy.stats import kstest

    r = np.asarray(ratio, dtype=float)
    r = r[np.isfinite(r)]
    if r.size < 10:
        raise InputError("contacts.rej_ratio.size", int(r.size), ">= 10 rejuvenated contacts")
    r = np.clip(r, 0.0, 1.0)
    ks = kstest(r, "uniform")
    return {"n": int(r.size), "ks_D": float(ks.statistic), "p_value": float(ks.pvalue),
            "mean": float(r.mean()), "mean_if_uniform": 0.5,
            "fraction_at_limit": float(np.mean(r > 0.99)), "holds": bool(ks.statistic < 0.1)}


def smoothed_F(tw: ArrayLike, F: ArrayLike, at: ArrayLike, width: float = np.sqrt(2.0)
               ) -> NDArray[np.float64]:
    """Mean of ``F`` over the taps in ``[at / width, at * width]`` (a log-window).

    ``F`` per tap is a small count fraction: its aging trend is only visible averaged over a
    window that widens with ``t_w``, as ``tau(t_w)`` itself is measured over ~``t_w`` taps.
    """
    tw = np.asarray(tw, float)
    F = np.asarray(F, float)
    out = []
    for a in np.atleast_1d(np.asarray(at, float)):
        lo, hi = (a / width, a * width) if a > 0 else (-0.5, 0.5)
        m = (tw >= lo) & (tw <= hi)
        out.append(F[m].mean() if m.any() else np.nan)
    return np.asarray(out)


def check_tau_tracks_inverse_F(tw: ArrayLike, tau: ArrayLike, tau_err: ArrayLike,
                              F_tw: ArrayLike, F: ArrayLike) -> dict:
    """Does ``tau(t_w)`` scale as ``1 / F(t_w)``, as the paper argues from DWS?

    Fits ``tau = C F^-gamma`` with ``F`` smoothed over a log-window around each ``t_w``;
    ``holds`` when the 95 % interval of ``gamma`` contains 1, ``None`` when ``F`` changes by
    less than a factor 2 over the ``t_w`` (then the test has no lever arm).
    """
    tw = np.asarray(tw, float)
    Fs = smoothed_F(F_tw, F, tw)
    # t_w = 0 is left out as in the power law of tau(t_w): its window holds a single tap.
    ok = np.isfinite(Fs) & (Fs > 0) & (tw > 0)
    if ok.sum() < 3:
        raise InputError("tau_vs_F.n_points", int(ok.sum()), ">= 3 t_w with tau and F > 0")
    r = fits.fit_power_law(1.0 / Fs[ok], np.asarray(tau, float)[ok],
                           np.asarray(tau_err, float)[ok])
    lo, hi = r.ci["beta"]
    lc = np.corrcoef(np.log(1 / Fs[ok]), np.log(np.asarray(tau, float)[ok]))[0, 1]
    lever = float(np.ptp(np.log(Fs[ok])))
    out = {"gamma": r["beta"], "gamma_err": r.error("beta"), "gamma_ci95": [lo, hi],
           "C": float(np.exp(r["ln_A"])), "log_correlation": float(lc),
           "reduced_chi2": r.reduced_chi2, "n": int(ok.sum()), "F_range_ln": lever,
           "holds": bool(lo <= 1 <= hi)}
    if lever < MIN_LN_F_RANGE:
        # F hardly changes: tau ~ 1/F cannot be told from tau = const.
        out["holds"] = None
        out["message"] = (f"F varies by a factor {np.exp(lever):.2f} only (< "
                          f"{np.exp(MIN_LN_F_RANGE):.0f}): no lever arm to test tau ~ 1/F")
    return out


# ---------------------------------------------------------------------- model runs


def _trap_module():
    try:
        from taplab.analysis.trap import model as trap_model
    except ImportError as exc:  # pragma: no cover - depends on the installed tree
        raise ConfigError(f"the trap model (taplab.analysis.trap.model) is unavailable: {exc}"
                          ) from None
    return trap_model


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
    tm = _trap_module()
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
    tm = _trap_module()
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
    q = fits._t_quantile(max(dof, 1))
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


def first_tap_check(c: DEMContacts, x: float) -> dict:
    """The paper's exact first-tap yield ``x ln(1 + 1/x)`` against the DEM's first tap."""
    F0 = x * np.log1p(1 / x)
    i = int(np.argmin(c.tw))
    return {"F_first_model": float(F0), "F_first_dem": float(c.F[i]),
            "F_first_dem_err": float(c.F_err[i])}


# ---------------------------------------------------------------------- reading a run


def _first(group, names):
    for n in names:
        if group is not None and n in group:
            return group[n][()]
    return None


def contacts_from_run(h5, taps: dict, stage: str) -> tuple[DEMContacts | None, list[str]]:
    """Collect the model inputs of the probing stage from an open ``run.h5``.

    ``F`` per tap is ``/taps/yielded_fraction`` (lost + slid over the contacts before the
    tap: the model's F, whose contacts are renewed, not created), else
    ``/taps/sliding_fraction``, of the stage's taps (``t_w`` = gentle taps before it),
    counted on ``/taps/n_contacts`` contacts when recorded, else on the mean
    number of pair contacts of the kept states. The per-depth statistics are read from
    ``/analysis/yields`` (``depth_edges``, ``n_in_bin``, ``n_yielded``, ``rho_rej``,
    ``rho_initial``, ``rej_ratio``) and the force histograms from ``/analysis/forces``
    (``edges``, ``t_w``, ``counts``), with ``sigma0`` and ``mu`` as attributes of
    ``/analysis``; what is missing is reported in the returned messages.
    """
    msgs: list[str] = []
    column = "yielded_fraction" if "yielded_fraction" in taps else "sliding_fraction"
    if column not in taps or "index" not in taps or "stage" not in taps:
        return None, ["/taps/sliding_fraction missing: run `taplab analyze` first"]
    st = np.asarray(taps["stage"]) == stage
    idx = np.asarray(taps["index"], dtype=float)[st]
    F = np.asarray(taps[column], dtype=float)[st]
    order = np.argsort(idx)
    idx, F = idx[order], F[order]
    tw = idx - idx[0]
    ok = np.isfinite(F)
    over = int(np.sum(F[ok] > 1))
    if over:
        msgs.append(f"{column} > 1 in {over} taps of stage {stage!r} (max "
                    f"{np.nanmax(F):.3g}): clipped to 1; the yield count of those taps "
                    "exceeds the contacts it was normalised by")
        F = np.where(np.isfinite(F), np.minimum(F, 1.0), F)
    if ok.sum() < 3:
        return None, [f"only {int(ok.sum())} taps of stage {stage!r} with a sliding fraction"]
    if "n_contacts" in taps:
        n = np.asarray(taps["n_contacts"], dtype=float)[st][order]
    else:
        counts = [len(h5["states"][k]["pairs"]["id_i"]) for k in h5.get("states", {})
                  if "pairs" in h5["states"][k] and "id_i" in h5["states"][k]["pairs"]]
        if counts:
            n = np.full(len(F), float(np.mean(counts)))
            msgs.append("F counted on the mean number of pair contacts of the kept states")
        else:
            n = np.full(len(F), 1000.0)
            msgs.append("number of contacts unknown: F errors assume 1000 contacts per tap")
    an = h5.get("analysis")
    attrs = dict(an.attrs) if an is not None else {}
    y = an.get("yields") if an is not None else None
    fgrp = an.get("forces") if an is not None else None
    kw = {}
    if y is not None and "depth_edges" in y:
        kw = dict(depth_edges=y["depth_edges"][()], n_in_bin=_first(y, ["n_in_bin"]),
                  n_yielded=_first(y, ["n_yielded"]), rho_rej=_first(y, ["rho_rej"]),
                  rho_initial=_first(y, ["rho_initial"]), rej_ratio=_first(y, ["rej_ratio"]))
    else:
        msgs.append("/analysis/yields missing: omega_y(u) and rho_rej(u) not available")
    if fgrp is not None and "edges" in fgrp:
        kw.update(force_edges=fgrp["edges"][()], force_tw=_first(fgrp, ["t_w"]),
                  force_counts=_first(fgrp, ["counts"]))
    sigma0 = float(attrs.get("sigma0", 1.0))
    mu = float(attrs.get("mu", 1.0))
    if "mu" not in attrs:
        msgs.append("friction coefficient not recorded under /analysis: mu = 1 assumed")
    try:
        c = DEMContacts(tw=tw[ok], F=F[ok], n_contacts=n[ok], sigma0=sigma0, mu=mu, **kw)
    except InputError as exc:
        msgs.append(f"contact statistics unusable: {exc}")
        c = DEMContacts(tw=tw[ok], F=F[ok], n_contacts=n[ok], sigma0=sigma0, mu=mu)
    return c, msgs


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
    tm = _trap_module()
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
    tm = _trap_module()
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
