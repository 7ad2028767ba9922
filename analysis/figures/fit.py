"""Figures of ``taplab fit``: the paper's Figs. 1-3 from the DEM and the trap-model comparison.

Every function takes already computed results and a target path, draws with the Agg backend
and returns the path. The paper's values are drawn in where it gives one (alpha = 0.8,
tau ~ t_w^1.2, the model's tau ~ t_w).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from taplab.analysis.figures.canvas import pyplot, save
from taplab.analysis.fits import stretched_exponential
from taplab.analysis.model_compare import smoothed_F, wilson_interval

PAPER_ALPHA = 0.8
PAPER_BETA = 1.2






def correlation_functions(res, path: Path, n_curves: int = 3) -> Path:
    """Fig. 2: ``g(t_w, t)`` against ``t`` for a few ``t_w``, with the stretched-exponential fits.

    Parameters
    ----------
    res
        :class:`taplab.analysis.aging.AgingResult`.
    """

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    # Waiting times with a successful fit first (Fig. 2 shows measured decays), spread over
    # their range; only when there are none, the first measured curves.
    fitted = [tw for tw, r in sorted(res.per_tw.items()) if r.success]
    if fitted:
        pick = sorted({fitted[round(i)] for i in np.linspace(0, len(fitted) - 1,
                                                                  min(n_curves, len(fitted)))})
    else:
        pick = sorted(set(res.tw.tolist()))[:n_curves]
    colors = plt.cm.viridis(np.linspace(0, 0.85, max(len(pick), 1)))
    for tw, col in zip(pick, colors, strict=False):
        t, g, e = res.curve(tw)
        ax.errorbar(t, g, yerr=e, fmt="o-", ms=4, color=col, label=f"DEM, $t_w$ = {tw}")
        r = res.per_tw.get(tw)
        if r is not None and r.success:
            tt = np.logspace(np.log10(max(t.min(), 1) / 2), np.log10(t.max() * 2), 100)
            ax.plot(tt, stretched_exponential(tt, r["tau"], r["alpha"]), "--", color=col,
                    label=fr"fit $\tau$ = {r['tau']:.3g}, $\alpha$ = {r['alpha']:.2f}")
    ax.set_xscale("log")
    ax.set_xlabel("lag $t$ [taps]")
    ax.set_ylabel("$g(t_w, t)$ (Eq. 1, Siegert $|g_1|^2$) [1]")
    ax.set_ylim(-0.05, 1.05)
    ax.set_title(f"Synthetic MSDWS, L/l* = {res.optics.L_over_lstar:g}, "
                 f"$\\lambda$ = {res.optics.wavelength * 1e9:.0f} nm")
    ax.legend(fontsize=7)
    return save(fig, path)


def tau_vs_tw(curves: Sequence[dict], path: Path) -> Path:
    """Fig. 3: ``tau(t_w)`` on log-log axes for several runs (``phi_s``), with the power laws.

    Parameters
    ----------
    curves
        One dict per run: ``t_w``, ``tau``, ``tau_err``, ``label`` and optional ``beta``,
        ``ln_A`` of its power law.
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    all_tw = []
    for i, c in enumerate(curves):
        tw = np.asarray(c["t_w"], float)
        tau = np.asarray(c["tau"], float)
        m = tw > 0
        if not m.any():
            continue
        all_tw.extend(tw[m])
        err = np.asarray(c["tau_err"], float)[m]
        line = ax.errorbar(tw[m], tau[m], yerr=err, fmt="os^vd"[i % 5], ms=4, label=c["label"])
        if c.get("beta") is not None:
            xx = np.logspace(np.log10(tw[m].min()), np.log10(tw[m].max()), 50)
            ax.plot(xx, np.exp(c["ln_A"]) * xx ** c["beta"], "-", color=line[0].get_color(),
                    lw=1, label=fr"$\tau \propto t_w^{{{c['beta']:.2f}}}$")
    if all_tw:
        # The paper's law and the model's, pinned to the first measured curve's geometric mean.
        c0 = next(c for c in curves if np.any(np.asarray(c["t_w"], float) > 0))
        tw = np.asarray(c0["t_w"], float)
        tau = np.asarray(c0["tau"], float)
        m = tw > 0
        xm, ym = np.exp(np.mean(np.log(tw[m]))), np.exp(np.mean(np.log(tau[m])))
        xx = np.logspace(np.log10(min(all_tw)), np.log10(max(all_tw)), 50)
        ax.plot(xx, ym * (xx / xm) ** PAPER_BETA, "k:", label=r"paper: $t_w^{1.2\pm0.2}$")
        ax.plot(xx, ym * (xx / xm), color="0.6", ls="-.", label=r"trap model: $t_w^{1}$")
        ax.legend(fontsize=7)
    else:
        # an empty figure would read as a plotting failure: say why it is empty
        ax.text(0.5, 0.5, r"no $\tau$ measured at any $t_w > 0$", ha="center",
                va="center", transform=ax.transAxes)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("$t_w$ [gentle taps]")
    ax.set_ylabel(r"$\tau$ [taps]")
    return save(fig, path)


def draw_compaction(ax, curves: Sequence[dict]) -> None:
    """Draw Fig. 1 on ``ax``: ``phi(n)`` of each run, and each law over the taps it was fitted to.

    Parameters
    ----------
    ax
        A matplotlib ``Axes``.
    curves
        As :func:`compaction` takes them.
    """
    for i, c in enumerate(curves):
        n, phi = np.asarray(c["n"], float), np.asarray(c["phi"], float)
        # a curve whose laws could not be fitted says why in its own legend entry
        label = c["label"] + (f": {c['note']}" if c.get("note") else "")
        line = ax.plot(n, phi, "os^vd"[i % 5], ms=3, mfc="none", label=label)[0]
        col = line.get_color()
        if c.get("n_probe") is not None:
            ax.axvline(c["n_probe"], color=col, lw=0.6, ls=":")
        nf = np.asarray(c.get("n_fit", n), float)
        if nf.size == 0:  # nothing fitted (too few taps, or no finite phi)
            continue
        # a law is drawn over the taps it describes only: run on, it would pass through the
        # probing stage's plateau as if it predicted it
        nn = np.geomspace(max(nf.min(), 1), max(nf.max(), 1), 200)
        fitted_to = c.get("fitted_to") or f"taps {nf.min():g}–{nf.max():g}"
        for name, style in (("knight", "-"), ("stretched", "--")):
            r = c.get("fits", {}).get(name)
            if r is None or not r.success:
                continue
            # a law fitted to the probe's own taps counts them from its first
            ax.plot(nn, r.predict(nn - c.get("n_offset", 0.0)), style, color=col, lw=1,
                    label=f"{name}, fitted to {fitted_to}: $\\phi_f$ = {r['phi_f']:.4f}, "
                          f"$\\chi^2_\\nu$ = {r.reduced_chi2:.2g}")
    ax.set_xscale("log")
    ax.set_xlabel("taps $n$ (dotted: first gentle tap)")
    ax.set_ylabel(r"packing fraction $\phi$ [1]")
    # below the axes: the legend names the fitted taps and is long, and inside it would hide
    # the plateau or the rise
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16))


def compaction(curves: Sequence[dict], path: Path) -> Path:
    """Fig. 1: ``phi(n)`` of one or several runs with the two compaction laws.

    Parameters
    ----------
    curves
        One dict per run: ``n`` and ``phi`` of every tap, ``label``, optional ``n_probe``
        (first tap of the probing stage, marked on the curve) and ``fits`` (``{"knight":
        FitResult, "stretched": FitResult}``), drawn over the range of the taps they were
        fitted on, ``n_fit``, and labelled with ``fitted_to`` (those taps in words; by
        default their range); ``note`` says why no law is drawn
        (:func:`taplab.analysis.compaction.fit_compaction`).
    """
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 4))
    draw_compaction(ax, curves)
    return save(fig, path)


def model_comparison(contacts, scores: Sequence, path: Path, exp_fit: dict | None = None,
                     force_models: dict | None = None) -> Path:
    """DEM against the trap model: ``F(t_w)``, ``omega_y(u)`` and normal-force distributions.

    Parameters
    ----------
    contacts
        :class:`taplab.analysis.model_compare.DEMContacts` (or None to draw F only).
    scores
        :class:`taplab.analysis.model_compare.ModelScore` objects to overlay on the DEM's F.
    exp_fit
        Output of ``check_exponential_yield`` (drawn on the omega panel).
    force_models
        ``{t_w: density on contacts.force_edges}`` from the model, if available.
    """

    plt = pyplot()
    has_forces = contacts.force_counts is not None and contacts.force_edges is not None
    has_depths = contacts.has_depths
    ncol = 1 + has_depths + has_forces
    fig, axes = plt.subplots(1, ncol, figsize=(5 * ncol, 4), squeeze=False)
    axes = list(axes[0])
    ax = axes.pop(0)
    tw1 = contacts.tw + 1
    ax.plot(tw1, np.where(contacts.F > 0, contacts.F, np.nan), ".", color="0.7", ms=3,
            label="DEM, per tap")
    grid = np.unique(np.round(np.logspace(0, np.log10(max(contacts.tw.max(), 1)), 15)))
    ax.plot(grid + 1, smoothed_F(contacts.tw, contacts.F, grid), "ko", ms=4,
            label="DEM, log-window mean")
    for s in scores:
        lab = s.name.replace("_", " ")
        if "dsigma_over_sigma0" in s.params:
            lab += fr", $\delta\sigma/\mu\sigma_0$ = {s.params['dsigma_over_sigma0']:.3g}"
        ax.plot(tw1, s.F_model, "-", label=f"{lab} ($\\chi^2_\\nu$ = {s.reduced_chi2:.2g})")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("tap $t_w + 1$")
    ax.set_ylabel("yield fraction per tap $F$ [1]")
    ax.legend(fontsize=7)

    if has_depths:
        _omega_panel(axes.pop(0), contacts, exp_fit)
    if has_forces:
        _force_panel(plt, axes.pop(0), contacts, force_models)
    fig.tight_layout()
    return save(fig, path)


def _omega_panel(ax, contacts, exp_fit):
    om = contacts.omega
    lo, hi = wilson_interval(contacts.n_yielded, contacts.n_in_bin)
    u = contacts.depth / (contacts.mu * contacts.sigma0)
    m = contacts.n_in_bin > 0
    ax.errorbar(u[m], np.where(om[m] > 0, om[m], np.nan),
                yerr=[np.clip(om[m] - lo[m], 0, None), hi[m] - om[m]], fmt="o", ms=4,
                label="DEM (95 % Wilson)")
    if exp_fit:
        uu = np.linspace(0, u[m].max() if m.any() else 1, 100)
        for key, style in (("fixed_amplitude", "-"), ("free_amplitude", "--")):
            r = exp_fit.get(key, {})
            if r.get("success"):
                a = r.get("amplitude", 1.0)
                ax.plot(uu, a * np.exp(-uu / r["dsigma_over_sigma0"]), style,
                        label=fr"$A e^{{-u/\delta\sigma}}$, $\delta\sigma/\mu\sigma_0$ = "
                              fr"{r['dsigma_over_sigma0']:.3g}, p = {r['p_value']:.2g}")
    ax.set_yscale("log")
    ax.set_xlabel(r"trap depth $u / \mu\sigma_0 = (\mu\sigma_n - \sigma_t)/\mu\sigma_0$ [1]")
    ax.set_ylabel(r"yield probability per tap $\omega_y$ [1]")
    ax.legend(fontsize=7)


def _force_panel(plt, ax, contacts, force_models):
    e = contacts.force_edges / contacts.sigma0
    ctr = 0.5 * (e[1:] + e[:-1])
    w = np.diff(e)
    # At most five waiting times, log-spaced, as in the paper's Fig. 4.
    tws = np.asarray(contacts.force_tw, float)
    want = np.unique(np.geomspace(max(tws.min(), 1), max(tws.max(), 1), 5).round())
    pick = sorted({int(np.argmin(np.abs(tws - w))) for w in want} | {int(np.argmin(tws))})
    cols = plt.cm.viridis(np.linspace(0, 0.85, len(pick)))
    for i, col in zip(pick, cols, strict=True):
        tw, cnt = tws[i], contacts.force_counts[i]
        tot = cnt.sum()
        if tot <= 0:
            continue
        ax.plot(ctr, np.where(cnt > 0, cnt / (tot * w), np.nan), "o", ms=3, color=col,
                label=f"DEM $t_w$ = {int(tw)}")
        if force_models and int(tw) in force_models:
            ax.plot(ctr, force_models[int(tw)], "-", color=col, lw=1)
    ax.set_yscale("log")
    ax.set_xlabel(r"normal force $\sigma_n/\sigma_0$ [1]")
    ax.set_ylabel(r"density $P(\sigma_n)$ [1/$\sigma_0$] (lines: model)")
    ax.legend(fontsize=7)


def exponents_vs_phi(rows: Sequence[dict], path: Path) -> Path:
    """alpha and beta against phi_s for the members of a sweep, with the experiment's bands.

    Parameters
    ----------
    rows
        One dict per run: ``phi_s``, ``alpha``, ``beta`` and their ``*_ci95``; missing values
        are skipped. A row of a replica set holds means and their ``*_sem`` instead
        (``phi_s_sem`` too): its error bars are then ± one standard error over packs.
    """
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.6), sharex=True)
    for ax, key, paper, band in ((axes[0], "alpha", PAPER_ALPHA, 0.2),
                                 (axes[1], "beta", PAPER_BETA, 0.2)):
        ax.axhspan(paper - band, paper + band, color="0.85",
                   label=f"experiment: {paper} $\\pm$ {band}")
        pts = [(r["phi_s"], r[key], _interval(r, key), r.get("phi_s_sem") or 0.0)
               for r in rows if r.get("phi_s") is not None and r.get(key) is not None]
        if pts:
            x = np.array([p[0] for p in pts])
            y = np.array([p[1] for p in pts])
            ci = np.array([p[2] if p[2] else (p[1], p[1]) for p in pts], float)
            ax.errorbar(x, y, yerr=[y - ci[:, 0], ci[:, 1] - y],
                        xerr=[p[3] for p in pts], fmt="o", ms=5, capsize=3, label="DEM")
        ax.set_xlabel(r"$\phi_s$ (bulk, when the gentle taps start)")
        ax.set_ylabel(fr"$\{key}$")
        ax.legend(fontsize=7)
    axes[0].set_title(r"stretching: $g = e^{-(t/\tau)^\alpha}$", fontsize=9)
    axes[1].set_title(r"aging: $\tau \propto t_w^\beta$", fontsize=9)
    fig.tight_layout()
    return save(fig, path)


def _interval(row: dict, key: str) -> tuple[float, float] | None:
    """The error bar of ``row[key]``: ± its pack-to-pack sem if given, else its ci95."""
    sem = row.get(f"{key}_sem")
    if sem is not None:
        return (row[key] - sem, row[key] + sem)
    return row.get(f"{key}_ci95")
