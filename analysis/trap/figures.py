"""The paper's Fig. 4 and the aging exponents of the trap model.

* :func:`measure_exponents` — exponents of ``1/F(t)`` and ``tau(t_w)`` (fit of the log-log
  slope over a range, and per decade) in either clock;
* :func:`figure_distributions` — Fig. 4: (a) normal-force distributions at ``t_w = 1 ..
  1e4``, (b) the tangential distribution at ``sigma_n = sigma0``;
* :func:`figure_exponents` — ``1/F(t)`` and ``tau(t_w)`` with their local exponents, the
  paper's "linear" claim and the experiment's ``t_w^(1.2 +- 0.2)``.
"""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis.trap import forms
from taplab.analysis.trap.model import AccuracyWarning, TrapModel

PAPER_TW = (1, 10, 100, 1000, 10000)
EXPERIMENT_EXPONENT = (1.2, 0.2)


def local_exponent(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``d ln y / d ln t`` by centred differences on a log-spaced grid."""
    return np.gradient(np.log(y), np.log(t))


def slope(t: np.ndarray, y: np.ndarray) -> float:
    """Least-squares slope of ``ln y`` against ``ln t``."""
    return float(np.polyfit(np.log(t), np.log(y), 1)[0])


def measure_exponents(dsigma: float, sigma0: float = 1.0, clock: str = "continuous",
                      t_range: tuple[float, float] = (10.0, 1e4),
                      levels: tuple[float, ...] = (0.9,)) -> dict[str, Any]:
    """Exponents of ``1/F`` and of ``tau`` over ``t_range`` (and per decade within it).

    Returns a mapping with ``inv_F`` and ``tau_<level>`` entries, each holding the fitted
    exponent over the whole range and the list of per-decade exponents.
    """
    lo, hi = np.log10(t_range[0]), np.log10(t_range[1])
    t = np.logspace(lo, hi, round(8 * (hi - lo)) + 1)
    if clock == "taps":
        t = np.unique(np.round(t))
    sol = TrapModel(dsigma, sigma0).solve(t, clock)
    decades = np.arange(np.floor(lo), np.ceil(hi))

    def per_decade(y: np.ndarray) -> list[float]:
        out = []
        for d in decades:
            sel = (t >= 10.0 ** d * (1 - 1e-9)) & (t <= 10.0 ** (d + 1) * (1 + 1e-9))
            if sel.sum() >= 2:
                out.append(slope(t[sel], y[sel]))
        return out

    res: dict[str, Any] = {"clock": clock, "dsigma": dsigma, "sigma0": sigma0,
                           "t_range": list(t_range), "decades": [f"1e{int(d)}-1e{int(d) + 1}"
                                                                 for d in decades]}
    res["inv_F"] = {"exponent": slope(t, 1.0 / sol.F), "per_decade": per_decade(1.0 / sol.F)}
    for level in levels:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AccuracyWarning)
            tau = sol.tau(t, level=level)
        ok = np.isfinite(tau)
        key = f"tau_{level:.3g}"
        if ok.sum() >= 2:
            res[key] = {"level": level, "exponent": slope(t[ok], tau[ok]),
                        "per_decade": per_decade(np.where(ok, tau, np.nan)),
                        "unreached": int((~ok).sum())}
        else:
            res[key] = {"level": level, "exponent": None, "per_decade": [],
                        "unreached": int((~ok).sum())}
    return res


def figure_distributions(path: str | Path, dsigma: float = 0.05, sigma0: float = 1.0,
                         clock: str = "continuous", t_w: tuple[int, ...] = PAPER_TW) -> Path:
    """Fig. 4 of the paper: (a) ``P(sigma_n, t_w)``, (b) ``P(sigma_n = sigma0, sigma_t, t_w)``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sol = TrapModel(dsigma, sigma0).solve(list(t_w), clock)
    sn = np.linspace(0.005, 4.0, 200) * sigma0
    st = np.linspace(0.0, 1.0, 201) * sigma0
    fig, (ax_a, ax_b) = plt.subplots(1, 2, figsize=(10, 4.2))
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, len(t_w)))
    rej_n = np.exp(-sn / sigma0) / sigma0
    ax_a.plot(sn / sigma0, rej_n * sigma0, "k--", lw=1, label=r"$P_{rej}$")
    for tw, c in zip(t_w, colours, strict=True):
        ax_a.plot(sn / sigma0, sol.normal_distribution(sn, tw) * sigma0, color=c,
                  label=rf"$t_w = {tw:g}$")
        ax_b.plot(st / sigma0, sol.tangential_distribution(sigma0, st, tw) * sigma0 ** 2,
                  color=c, label=rf"$t_w = {tw:g}$")
    ax_b.plot(st / sigma0, forms.p_rej_paper(sigma0, st, sigma0) * sigma0 ** 2, "k--",
              lw=1, label=r"$P_{rej}$")
    ax_a.set_xlabel(r"normal force $\sigma_n/\sigma_0$ [1]")
    ax_a.set_ylabel(r"$\sigma_0\,P(\sigma_n, t_w)$ [1]")
    ax_a.set_title(rf"(a) normal forces, $\overline{{\delta\sigma}} = {dsigma / sigma0:g}\,"
                   rf"\sigma_0$ ({clock})")
    ax_b.set_xlabel(r"tangential force $\sigma_t/\sigma_0$ at $\sigma_n = \sigma_0$ [1]")
    ax_b.set_ylabel(r"$\sigma_0^2\,P(\sigma_0, \sigma_t, t_w)$ [1]")
    ax_b.set_title("(b) tangential forces at the mean normal force")
    for ax in (ax_a, ax_b):
        ax.legend(fontsize=8)
        ax.grid(alpha=0.3)
    return _save(fig, path)


def figure_exponents(path: str | Path, dsigma: float = 0.05, sigma0: float = 1.0,
                     t_range: tuple[float, float] = (1.0, 1e4), level: float = 0.9) -> Path:
    """``1/F(t)`` and ``tau(t_w)`` in both clocks with their local exponents."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    lo, hi = np.log10(t_range[0]), np.log10(t_range[1])
    fig, (ax, ax_e) = plt.subplots(2, 1, figsize=(6.5, 7), sharex=True)
    for clock, ls in (("continuous", "-"), ("taps", "--")):
        t = np.logspace(lo, hi, round(10 * (hi - lo)) + 1)
        if clock == "taps":
            t = np.unique(np.round(t))
        sol = TrapModel(dsigma, sigma0).solve(t, clock)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AccuracyWarning)
            tau = sol.tau(t, level=level)
        ok = np.isfinite(tau)
        ax.loglog(t, 1.0 / sol.F, ls, color="C0", label=f"1/F ({clock})")
        ax.loglog(t[ok], tau[ok], ls, color="C1", label=rf"$\tau$, level {level:g} ({clock})")
        ax_e.semilogx(t, local_exponent(t, 1.0 / sol.F), ls, color="C0")
        if ok.sum() > 2:
            ax_e.semilogx(t[ok], local_exponent(t[ok], tau[ok]), ls, color="C1")
    tt = np.array([t_range[0], t_range[1]])
    ax.loglog(tt, 10 * tt, ":", color="grey", label=r"paper: $\propto t$")
    ax_e.axhline(1.0, color="grey", ls=":", label="paper: linear")
    e, de = EXPERIMENT_EXPONENT
    ax_e.axhspan(e - de, e + de, color="C3", alpha=0.15, label=r"experiment $1.2 \pm 0.2$")
    ax.set_ylabel(r"$1/F$ and $\tau$ [taps]")
    ax.set_title(rf"trap model, $\overline{{\delta\sigma}} = {dsigma / sigma0:g}\,\sigma_0$")
    ax.legend(fontsize=8)
    ax_e.set_xlabel(r"elapsed time $t$, waiting time $t_w$ [taps]")
    ax_e.set_ylabel(r"local exponent $d\ln(\cdot)/d\ln t$ [1]")
    ax_e.set_ylim(0, 2)
    ax_e.legend(fontsize=8)
    for a in (ax, ax_e):
        a.grid(alpha=0.3, which="both")
    return _save(fig, path)


def _save(fig, path: str | Path) -> Path:
    """Lay out, write (120 dpi, parents made) and close ``fig``; returns the path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
