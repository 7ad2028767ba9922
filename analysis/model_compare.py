"""The mean-field trap model of the paper confronted with the DEM.

Inputs are what the contact analysis measures on the rest states of the probing stage
(:class:`DEMContacts`): the yield fraction of each gentle tap, the yield probability of a
contact as a function of its trap depth ``u = mu sigma_n - |sigma_t|`` with binomial
confidence intervals, the depth distribution of rejuvenated contacts, the normal-force
histograms at a few ``t_w`` and the mean normal force ``sigma0``.

Three things are done with them:

* the model's hypotheses are tested on the DEM (:func:`check_exponential_yield`,
  :func:`check_uniform_tangential`, :func:`check_tau_tracks_inverse_F`), here;
* the model is run on the measured ``omega(u)`` and ``rho_rej(u)`` with no free parameter
  (:func:`taplab.analysis.model_runs.predict_parameter_free`);
* the paper's forms are fitted to the DEM's ``F(t_w)`` with ``dsigma / (mu sigma0)`` (and
  optionally the number of model time units per tap) free
  (:func:`taplab.analysis.model_runs.fit_paper_model`).

The model itself is solved by :mod:`taplab.analysis.trap.model`; these modules only feed it
and score it. Forces are in newtons, ``t_w`` in taps. ``dsigma_over_sigma0`` is reported in the
paper's convention ``x = dsigma / (mu sigma0)``: the paper sets mu = 1, and with mu != 1 the
model maps onto mu = 1 by ``sigma_t -> sigma_t / mu`` (the glass transition stays at x = 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from taplab.analysis import fits
from taplab.workflow.errors import InputError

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
        q = fits.t_quantile(dof)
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
