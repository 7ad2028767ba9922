"""Figures of a campaign: its cells' tau(t_w) with pack-to-pack bands, exponents, knobs.

Each function takes numbers already computed (a cell block of
:mod:`taplab.analysis.pipeline.campaign_report`) and a path, draws with the Agg backend and
returns the path.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis.figures.canvas import pyplot, save
from taplab.analysis.figures.fit import PAPER_ALPHA, PAPER_BETA


def tau_bands(cells: Sequence[dict[str, Any]], path: Path, title: str = "") -> Path:
    """Every cell's mean tau(t_w) over its passing packs, ± one sem (the paper's Fig. 3),
    drawn at the t_w where each of those packs measured tau (interpolated between its own)."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6, 4.4))
    drawn = False
    for i, c in enumerate(cells):
        t = np.asarray(c["tau"]["t_w"], float)
        m = np.asarray(c["tau"]["mean"], float)
        s = np.asarray(c["tau"]["sem"], float)
        n = np.asarray(c["tau"]["n"], int)
        # only where every pack has a tau: a mean whose packs change along the curve jumps
        ok = (t > 0) & np.isfinite(m) & (m > 0) & (n == (n.max() if n.size else 0))
        if not ok.any():
            continue
        color = f"C{i % 10}"
        phi = c.get("phi_s_mean")
        label = (f"{c['name']} ({c['n_passing']} packs"
                 + (f", $\\phi_s$ = {phi:.3f}" if phi is not None else "") + ")")
        ax.plot(t[ok], m[ok], "o-", ms=3, color=color, label=label)
        band = ok & np.isfinite(s)
        if band.any():
            ax.fill_between(t[band], np.maximum(m[band] - s[band], 0.1 * m[band]),
                            m[band] + s[band], color=color, alpha=0.2, lw=0)
        drawn = True
    if drawn:
        ax.set_xscale("log")
        ax.set_yscale("log")
        x0, x1 = ax.get_xlim()
        y0 = ax.get_ylim()[0]
        xx = np.geomspace(x0, x1, 20)
        ax.plot(xx, 2 * y0 * (xx / x0) ** PAPER_BETA, "k:", lw=1,
                label=r"paper: $\tau \propto t_w^{1.2 \pm 0.2}$")
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, r"no cell with $\tau$ at $t_w > 0$ over passing packs",
                ha="center", va="center", transform=ax.transAxes)
    ax.set_xlabel("$t_w$ [gentle taps]")
    ax.set_ylabel(r"$\tau$ [taps] (mean $\pm$ sem over packs)")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return save(fig, path)


def exponents(cells: Sequence[dict[str, Any]], path: Path) -> Path:
    """alpha and beta of every cell, mean ± sem over its passing packs, beside the paper's."""
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(max(6, 1.4 * len(cells) + 3), 3.6))
    x = np.arange(len(cells))
    for ax, key, paper in ((axes[0], "alpha", PAPER_ALPHA), (axes[1], "beta", PAPER_BETA)):
        ax.axhspan(paper - 0.2, paper + 0.2, color="0.88", label=f"paper: {paper} ± 0.2")
        m = np.array([np.nan if c.get(f"{key}_mean") is None else c[f"{key}_mean"]
                      for c in cells])
        s = np.array([0.0 if c.get(f"{key}_sem") is None else c[f"{key}_sem"] for c in cells])
        a = np.array([np.nan if c["all_packs"].get(f"{key}_mean") is None
                      else c["all_packs"][f"{key}_mean"] for c in cells])
        ax.errorbar(x, m, yerr=s, fmt="o", capsize=3, label="packs passing every control")
        ax.plot(x + 0.15, a, "x", color="0.4", label="all packs")
        ax.set_xticks(x, [c["name"] for c in cells], rotation=30, ha="right", fontsize=8)
        ax.set_ylabel(fr"$\{key}$")
        ax.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)


def paired_effects(paired: Sequence[dict[str, Any]], path: Path) -> Path:
    """Each knob's paired effect on beta, alpha and the late F, ± its sem over pairs."""
    plt = pyplot()
    names = [("beta", r"$\Delta\beta$"), ("alpha", r"$\Delta\alpha$"),
             ("F_late", r"$\Delta F$ ($t_w \geq 50$)")]
    fig, axes = plt.subplots(1, len(names), figsize=(11, 3.4))
    x = np.arange(len(paired))
    for ax, (key, label) in zip(axes, names, strict=True):
        m = np.array([np.nan if p.get(f"d_{key}_mean") is None else p[f"d_{key}_mean"]
                      for p in paired])
        s = np.array([0.0 if p.get(f"d_{key}_sem") is None else p[f"d_{key}_sem"]
                      for p in paired])
        ax.axhline(0, color="k", lw=0.8)
        ax.errorbar(x, m, yerr=s, fmt="o", capsize=3)
        for xi, p in zip(x, paired, strict=True):
            for v in (p.get(f"d_{key}_per_pack") or {}).values():
                if v is not None:
                    ax.plot(xi + 0.12, v, ".", color="0.5", ms=4)
        ax.set_xticks(x, [f"{p['cell']}\n({p['n_pairs']} pairs)" for p in paired], fontsize=7)
        ax.set_ylabel(label + r" (knob $-$ base)")
    fig.suptitle("paired by pack: mean ± sem of the differences (grey: each pair)", fontsize=9)
    fig.tight_layout()
    return save(fig, path)


def tau_vs_F(cells: Sequence[dict[str, Any]], path: Path) -> Path:
    """The exponent gamma of tau ~ F(> s)^-gamma per cell and slip scale (model: 1): the
    mean of the packs' own exponents with its Student-t 95 % interval."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    scales = list((cells[0].get("tau_vs_F") or {}).keys()) if cells else []
    width = 0.8 / max(1, len(scales))
    for j, key in enumerate(scales):
        xs, ms, lo, hi = [], [], [], []
        for i, c in enumerate(cells):
            b = (c.get("tau_vs_F") or {}).get(key) or {}
            m = b.get("gamma_packs_mean")
            if m is None:
                continue
            ci = b.get("gamma_packs_ci95") or [m, m]
            xs.append(i + (j - (len(scales) - 1) / 2) * width)
            ms.append(m)
            lo.append(m - ci[0])
            hi.append(ci[1] - m)
        if xs:
            ax.errorbar(xs, ms, yerr=[lo, hi], fmt="o", capsize=2, label=key)
    ax.axhline(1.0, color="k", ls=":", lw=1, label=r"trap model: $\tau \propto 1/F$")
    ax.set_xticks(range(len(cells)), [c["name"] for c in cells], rotation=30, ha="right",
                  fontsize=8)
    ax.set_ylabel(r"$\gamma$ in $\tau \propto F(>s)^{-\gamma}$ (packs, 95 %)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    return save(fig, path)
