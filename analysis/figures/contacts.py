"""Figures of the contact analysis (PNG, matplotlib Agg), with the literature drawn in.

Each function takes plain arrays / result objects, writes one PNG and returns its path, so
that ``taplab analyze`` and tests call them the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from taplab.analysis.figures.canvas import pyplot, save

#: Mueth, Jaeger & Nagel, PRE 57, 3164 (1998): P(f) = a (1 - b e^{-f^2}) e^{-beta f}.
MUETH = {"a": 3.0, "b": 0.75, "beta": 1.5}




def mueth(f: np.ndarray) -> np.ndarray:
    """The Mueth-Jaeger-Nagel fit of P(f / <f>) in a static 3-D pack."""
    f = np.asarray(f, float)
    return MUETH["a"] * (1 - MUETH["b"] * np.exp(-f * f)) * np.exp(-MUETH["beta"] * f)


def force_distributions(path: str | Path, curves: Sequence[tuple[str, object]],
                        tail_beta: float | None = None) -> Path:
    """P(f_n/<f_n>) on linear bins (left, log y) and logarithmic bins (right, log-log).

    ``curves`` is a list of (label, :class:`taplab.analysis.contacts.RestStateStats`).
    """
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4.2))
    for label, st in curves:
        h = st.fn_linear
        ok = h.density > 0
        a1.plot(h.centres[ok], h.density[ok], "o-", ms=3, label=label)
        g = st.fn_log
        ok = g.density > 0
        a2.loglog(g.centres[ok], g.density[ok], "o-", ms=3, label=label)
    f = np.linspace(0.0, 6.0, 200)
    a1.plot(f, mueth(f), "k--", lw=1, label="Mueth et al. 1998")
    a1.plot(f, np.exp(-f), "k:", lw=1, label=r"$e^{-f}$")
    if tail_beta is not None and np.isfinite(tail_beta):
        st0 = curves[-1][1]
        y1 = st0.fn_linear.density[np.searchsorted(st0.fn_linear.edges, 1.0)]
        a1.plot(f[f > 1], y1 * np.exp(-tail_beta * (f[f > 1] - 1)), "r-", lw=1,
                label=rf"tail fit $\beta$ = {tail_beta:.2f}")
    fl = np.logspace(-3, np.log10(8), 200)
    a2.loglog(fl, mueth(fl), "k--", lw=1)
    a1.set_yscale("log")
    a1.set_xlabel(r"$f_n / \langle f_n \rangle$ [1]")
    a1.set_ylabel(r"$P(f_n / \langle f_n \rangle)$ [1]")
    a2.set_xlabel(r"$f_n / \langle f_n \rangle$ [1]")
    a2.set_ylabel(r"$P(f_n / \langle f_n \rangle)$ [1]")
    a1.set_title("normal forces, linear bins")
    a2.set_title("normal forces, logarithmic bins")
    a1.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path, dpi=110, tight=False)


def mobilisation(path: str | Path, spring: np.ndarray, raw: np.ndarray) -> Path:
    """Histogram of k_t|history|/(mu F_n) against the raw |F_t|/(mu F_n), with the limit."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    bins = np.linspace(0, 1.5, 61)
    ax.hist(np.asarray(spring)[np.isfinite(spring)], bins=bins, histtype="step", lw=1.5,
            label=r"spring $k_t|\xi|/(\mu f_n)$", density=True)
    ax.hist(np.clip(np.asarray(raw)[np.isfinite(raw)], 0, 1.5), bins=bins, histtype="step",
            lw=1, ls="--", label=r"raw $|F_t|/(\mu f_n)$", density=True)
    ax.axvline(1.0, color="k", lw=0.8)
    ax.set_yscale("log")
    ax.set_xlabel("mobilisation [1]")
    ax.set_ylabel("probability density [1]")
    ax.set_title("distance to the Coulomb limit")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path, dpi=110, tight=False)


def joint(path: str | Path, edges: tuple[np.ndarray, np.ndarray], density: np.ndarray,
          friction: float, title: str = r"$P(\sigma_n, \sigma_t)$") -> Path:
    """Joint density of (sigma_n, sigma_t) / <sigma_n> with the Coulomb line."""
    plt = pyplot()
    from matplotlib.colors import LogNorm

    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    d = np.where(density > 0, density, np.nan)
    vmin = np.nanmin(d) if np.isfinite(d).any() else 1e-3
    vmax = np.nanmax(d) if np.isfinite(d).any() else 1.0
    m = ax.pcolormesh(edges[0], edges[1], d.T, norm=LogNorm(vmin=vmin, vmax=max(vmax, vmin * 10)),
                      shading="flat")
    fig.colorbar(m, ax=ax, label="density [1]")
    s = np.linspace(0, edges[0][-1], 10)
    ax.plot(s, friction * s, "r-", lw=1, label=r"Coulomb $\sigma_t = \mu \sigma_n$")
    ax.set_xlabel(r"$\sigma_n / \langle \sigma_n \rangle$ [1]")
    ax.set_ylabel(r"$\sigma_t / \langle \sigma_n \rangle$ [1]")
    ax.set_title(title)
    ax.legend(fontsize=8, loc="upper left")
    fig.tight_layout()
    return save(fig, path, dpi=110, tight=False)


def omega_y(path: str | Path, results: Sequence[tuple[str, object]]) -> Path:
    """Measured omega_y(depth) per tap amplitude with binomial intervals and the exp fit."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    floor = 1.0
    for label, om in results:
        c = om.centres
        fr = om.fraction
        ok = om.n > 0
        pos = ok & (fr > 0)
        if pos.any():
            floor = min(floor, float(np.min(fr[pos])))
        if (ok & (fr == 0)).any():
            floor = min(floor, float(np.min(om.hi[ok & (fr == 0)])))
        line = ax.errorbar(c[pos], fr[pos], yerr=[fr[pos] - om.lo[pos], om.hi[pos] - fr[pos]],
                           fmt="o", ms=4, capsize=2, label=label)
        zero = ok & (fr == 0)
        if zero.any():
            ax.plot(c[zero], om.hi[zero], "v", color=line[0].get_color(), ms=5,
                    label="_upper bounds (none yielded)")
        if np.isfinite(om.dsigma):
            u = np.linspace(0, om.edges[-1], 100)
            ax.plot(u, om.amplitude * np.exp(-u / om.dsigma), "-", color=line[0].get_color(),
                    lw=1, label=rf"$A e^{{-u/\delta\sigma}}$, $\delta\sigma$ = {om.dsigma:.3g}")
    ax.set_yscale("log")
    ax.set_ylim(max(floor / 10.0, 1e-6), 1.5)
    ax.set_xlabel(r"trap depth $(\mu\sigma_n - \sigma_t)/\langle\sigma_n\rangle$ [1]")
    ax.set_ylabel(r"yield probability per tap $\omega_y$ [1]")
    ax.set_title("yield probability against trap depth (paper: exponential)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path, dpi=110, tight=False)


def yield_fraction(path: str | Path, tap: np.ndarray, fraction: np.ndarray,
                   stage: np.ndarray | None = None, created: np.ndarray | None = None) -> Path:
    """F per tap on log-log axes (the paper's aging: F decays as the inverse of tau).

    ``created`` (contacts a tap created, over the contacts after it) is drawn dashed if given.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    tap = np.asarray(tap, float)
    fraction = np.asarray(fraction, float)
    stages = np.unique(stage) if stage is not None else [None]
    for s in stages:
        sel = np.ones(len(tap), bool) if s is None else np.asarray(stage) == s
        ok = sel & np.isfinite(fraction) & (fraction > 0)
        line = ax.plot(tap[ok], fraction[ok], "o-", ms=3,
                       label=str(s) if s is not None else None)
        if created is not None:
            y = np.asarray(created, float)
            okk = sel & np.isfinite(y) & (y > 0)
            ax.plot(tap[okk], y[okk], "s--", ms=2, lw=0.8, color=line[0].get_color(),
                    label="_created")
        zero = sel & (fraction == 0)
        if zero.any():
            ax.plot(tap[zero], np.full(zero.sum(), ax.get_ylim()[0]), "v", ms=4)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tap [1]")
    ax.set_ylabel(r"yield fraction $F$ per tap [1]")
    ax.set_title("F = (lost + slid) / contacts before; dashed: created / contacts after",
                 fontsize=9)
    if stage is not None:
        ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path, dpi=110, tight=False)


def renewed(path: str | Path, rej: dict, label: str = "") -> Path:
    """Normal-force density and tangential ratio of renewed contacts against the paper's P_rej."""
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    en = rej["edges_n"]
    c = 0.5 * (en[1:] + en[:-1])
    ok = rej["density_n"] > 0
    a1.plot(c[ok], rej["density_n"][ok], "o", ms=4, label=f"renewed contacts {label}")
    s = np.linspace(0, en[-1], 100)
    a1.plot(s, np.exp(-s), "k--", lw=1, label=r"paper $P_{rej}$: $e^{-\sigma_n/\sigma_0}/\sigma_0$")
    a1.set_yscale("log")
    a1.set_xlabel(r"$\sigma_n / \langle\sigma_n\rangle$ [1]")
    a1.set_ylabel("probability density [1]")
    a1.legend(fontsize=8)
    re = rej["ratio_edges"]
    a2.stairs(rej["ratio_density"], re, label="renewed contacts")
    a2.axhline(1.0, color="k", ls="--", lw=1, label="paper: uniform on [0, 1]")
    a2.set_xlabel(r"$\sigma_t / (\mu \sigma_n)$ [1]")
    a2.set_ylabel("probability density [1]")
    a2.legend(fontsize=8)
    fig.suptitle(f"freshly renewed contacts (n = {int(rej['n'])})")
    fig.tight_layout()
    return save(fig, path, dpi=110, tight=False)


def network_series(path: str | Path, tap: np.ndarray, coordination: np.ndarray,
                   coordination_nr: np.ndarray, at_limit: np.ndarray) -> Path:
    """Coordination number and fraction at the Coulomb limit against the tap number."""
    plt = pyplot()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
    t = np.maximum(np.asarray(tap, float), 0.5)
    a1.plot(t, coordination, "o-", ms=3, label="all particles")
    a1.plot(t, coordination_nr, "s-", ms=3, label="rattlers excluded")
    a1.set_xscale("log")
    a1.set_xlabel("tap (0 drawn at 0.5) [1]")
    a1.set_ylabel("coordination number Z [1]")
    a1.legend(fontsize=8)
    a2.plot(t, at_limit, "o-", ms=3)
    a2.set_xscale("log")
    a2.set_xlabel("tap (0 drawn at 0.5) [1]")
    a2.set_ylabel("fraction of contacts at the Coulomb limit [1]")
    fig.tight_layout()
    return save(fig, path, dpi=110, tight=False)




def slip_distribution(path: str | Path, edges: np.ndarray, hist: dict, stage: np.ndarray,
                      n_before: np.ndarray, thresholds: tuple[float, ...]) -> Path:
    """Fraction of the old contacts that yielded by more than a slip s, against s, per stage.

    Lost contacts count at every s (as in F). One curve per stage, the mean over its taps:
    a null tap's curve lies far below a gentle tap's wherever the slips are the drive's.
    The vertical lines are the absolute thresholds of ``sliding_fraction_by_slip_m``.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.2))
    counts = np.asarray(hist["counts"], float)
    above_each = (np.cumsum(counts[:, ::-1], axis=1)[:, ::-1] + hist["above"][:, None]
                  + hist["lost"][:, None])
    frac = above_each / np.maximum(np.asarray(n_before, float)[:, None], 1.0)
    for s in np.unique(stage):
        sel = np.asarray(stage) == s
        mean = frac[sel].mean(axis=0)
        ok = mean > 0
        ax.step(edges[:-1][ok], mean[ok], where="post",
                label=f"{s} ({int(sel.sum())} taps)")
    for t in thresholds:
        ax.axvline(t, color="grey", lw=0.7, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("slip s [m]")
    ax.set_ylabel("fraction of contacts lost or slipped > s [1]")
    ax.set_title("what counts as a yield: slips of the contacts, per stage", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return save(fig, path, dpi=110, tight=False)
