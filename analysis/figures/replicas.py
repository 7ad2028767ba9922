"""Figures of a replica set: each pack as a thin line, their mean with a pack-to-pack band.

Every function takes already computed curves (:class:`taplab.analysis.replica_stats.CurveSpread`
for the mean and band, plain arrays for the packs) and a target path, draws with the Agg
backend and returns the path. The band is the mean ± one standard error over packs; where
only one pack has a value there is no band.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from taplab.analysis.figures.canvas import pyplot, save
from taplab.analysis.figures.fit import PAPER_BETA
from taplab.analysis.replica_stats import CurveSpread


def _band(ax, x, spread: CurveSpread, label: str, color: str = "k", positive: bool = False):
    """Mean as a line with markers, mean ± sem as a shaded band; ``x`` maps the abscissae."""
    mean, sem = spread.mean, spread.sem
    keep = np.isfinite(mean) & ((mean > 0) if positive else True)
    if not keep.any():
        return
    xx = np.asarray(x, float)[keep]
    m, s = mean[keep], sem[keep]
    ax.plot(xx, m, "o-", color=color, ms=3, lw=1.5, label=label, zorder=3)
    ok = np.isfinite(s)
    if ok.any():
        lo = m[ok] - s[ok]
        if positive:  # on log axes a band reaching zero is cut at a tenth of the mean
            lo = np.maximum(lo, 0.1 * m[ok])
        ax.fill_between(xx[ok], lo, m[ok] + s[ok], color=color, alpha=0.2, lw=0,
                        label="± sem over packs", zorder=2)


def _mean_label(n: int) -> str:
    return f"mean of {n} pack{'' if n == 1 else 's'}"


def _packs(ax, curves: Sequence[tuple[str, np.ndarray, np.ndarray]], positive: bool = False):
    for label, x, y in curves:
        x, y = np.asarray(x, float), np.asarray(y, float)
        keep = np.isfinite(y) & ((y > 0) if positive else True)
        if keep.any():
            ax.plot(x[keep], y[keep], "-", lw=0.7, alpha=0.7, label=label)


def yield_fraction(packs: Sequence[tuple[str, np.ndarray, np.ndarray]], spread: CurveSpread,
                   path: Path, title: str = "") -> Path:
    """F per gentle tap against ``t_w + 1``: each pack thin, the mean with its sem band.

    Parameters
    ----------
    packs
        ``(label, t_w, F)`` of each pack.
    spread
        Mean and sem over the packs at each ``t_w``.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    _packs(ax, [(lbl, tw + 1, F) for lbl, tw, F in packs], positive=True)
    _band(ax, spread.x + 1, spread, _mean_label(len(packs)), positive=True)
    if not np.isfinite(spread.mean).any():
        ax.text(0.5, 0.5, "no yield fraction: run `taplab analyze` first", ha="center",
                va="center", transform=ax.transAxes)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("gentle tap $t_w + 1$")
    ax.set_ylabel("yield fraction per tap $F$ [1]")
    if title:
        ax.set_title(title, fontsize=9)
    ax.legend(fontsize=7)
    return save(fig, path)


def tau_vs_tw(panels: Sequence[tuple[str, Sequence[tuple[str, np.ndarray, np.ndarray]],
                                     CurveSpread]], path: Path) -> Path:
    """tau(t_w) on log-log axes, one panel per analysis (``taplab fit SET`` draws one).

    Parameters
    ----------
    panels
        ``(title, packs, spread)``: ``packs`` holds ``(label, t_w, tau)`` of each pack as
        measured, ``spread`` the mean and sem of tau interpolated at common ``t_w``.
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(5 * len(panels), 4), squeeze=False)
    for ax, (title, packs, spread) in zip(axes[0], panels, strict=True):
        _packs(ax, [(lbl, tw, tau) for lbl, tw, tau in packs
                    if np.any(np.asarray(tw, float) > 0)], positive=True)
        pos = spread.x > 0
        sub = CurveSpread(spread.x[pos], spread.mean[pos], spread.sem[pos], spread.n[pos])
        _band(ax, sub.x, sub, _mean_label(len(packs)), positive=True)
        if np.isfinite(sub.mean).any() and (sub.mean > 0).any():
            ok = np.isfinite(sub.mean) & (sub.mean > 0)
            x0, y0 = np.exp(np.mean(np.log(sub.x[ok]))), np.exp(np.mean(np.log(sub.mean[ok])))
            xx = np.geomspace(sub.x[ok].min(), max(sub.x[ok].max(), sub.x[ok].min() * 1.01), 50)
            ax.plot(xx, y0 * (xx / x0) ** PAPER_BETA, "k:", lw=1,
                    label=r"paper: $t_w^{1.2\pm0.2}$")
            ax.set_xscale("log")
            ax.set_yscale("log")
        else:
            # an empty panel would read as a plotting failure: say why it is empty
            ax.text(0.5, 0.5, r"no $\tau$ measured at any $t_w > 0$", ha="center",
                    va="center", transform=ax.transAxes)
        ax.set_xlabel("$t_w$ [gentle taps]")
        ax.set_ylabel(r"$\tau$ [taps]")
        ax.set_title(title, fontsize=9)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)


def compaction(packs: Sequence[tuple[str, np.ndarray, np.ndarray]], spread: CurveSpread,
               path: Path, n_probe: float | None = None, column: str = "phi") -> Path:
    """phi(n) of every pack thin, the mean with its sem band, the first gentle tap dotted.

    Parameters
    ----------
    packs
        ``(label, n, phi)`` of each pack (``n`` counts taps from 1).
    spread
        Mean and sem of phi over the packs at each ``n``.
    column
        Which packing fraction is drawn (``phi_bulk``, ``phi_surface``), for the axis label.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    _packs(ax, packs)
    _band(ax, spread.x, spread, _mean_label(len(packs)))
    if n_probe is not None:
        ax.axvline(n_probe, color="0.5", lw=0.8, ls=":")
    if spread.x.size and spread.x.min() > 0:
        ax.set_xscale("log")
    ax.set_xlabel("taps $n$ (dotted: first gentle tap)")
    ax.set_ylabel(f"packing fraction {column} [1]")
    ax.legend(fontsize=7)
    return save(fig, path)
