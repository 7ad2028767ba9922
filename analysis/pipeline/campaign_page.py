"""The figures and the HTML page of ``taplab campaign report``, from its numbers.

The numbers are :func:`taplab.analysis.pipeline.campaign_report.report_numbers`'; the page is
rendered by :func:`taplab.analysis.pipeline.report_html.render` (one file, figures embedded).
"""

from __future__ import annotations

import base64
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import replica_stats as rs
from taplab.analysis.figures import campaign as cfigs
from taplab.analysis.figures import fit as fit_figures
from taplab.analysis.figures import replicas as rfigs
from taplab.analysis.pipeline import pack_set
from taplab.analysis.pipeline.numtext import mean_sem, num
from taplab.analysis.pipeline.packs import Pack, fit_values
from taplab.analysis.pipeline.report_figures import Figure
from taplab.analysis.pipeline.report_html import (
    Page,
    Section,
    anchor,
    render,
    scroll,
    table_html,
)
from taplab.workflow import store

CAPTIONS = {
    "campaign_tau_tw.png": "tau(t_w) of every cell: mean ± sem over the packs that pass every "
                           "control, where each of them has a tau (the paper's Fig. 3 for the "
                           "fig3 campaign)",
    "campaign_cells_tau.png": "tau(t_w) of each cell: every pack (thin) and the mean ± sem",
    "campaign_exponents.png": "alpha and beta per cell, mean ± sem over passing packs (x: all "
                              "packs), beside the paper's",
    "campaign_exponents_phi.png": "alpha and beta against phi_s, mean ± sem over each cell's "
                                  "passing packs, beside the experiment's",
    "campaign_paired.png": "each knob's paired effect by pack on beta, alpha and the late F",
    "campaign_tau_vs_F.png": "the exponent of tau against F(> s): the mean of each cell's "
                             "passing packs' own, with its Student-t 95 % interval; the trap "
                             "model's is 1",
}


def figures(fig_dir: Path, numbers: Mapping[str, Any],
            packs: Mapping[str, Mapping[int, Pack]]) -> list[Path]:
    """Draw the report's figures into ``fig_dir``; the paths written."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    cells = numbers["cells"]
    out = [cfigs.tau_bands(cells, fig_dir / "campaign_tau_tw.png",
                           title=f"campaign {numbers['campaign']}")]
    panels = []
    for c in cells:
        mine = [p for p in packs[c["name"]].values() if p.fit is not None]
        curves = [(p.label + ("" if p.controls_passed else " (fails a control)"),
                   np.asarray(fit_values(p.fit)["tau"].get("t_w", []), float),
                   np.asarray(fit_values(p.fit)["tau"].get("tau", []), float)) for p in mine]
        t = c["tau"]
        spread = rs.CurveSpread(np.asarray(t["t_w"], float), np.asarray(t["mean"], float),
                                np.asarray(t["sem"], float), np.asarray(t["n"], np.int64))
        panels.append((f"{c['name']}: {c['n_passing']} of {c['n_packs']} packs pass",
                       curves, spread))
    if panels:
        out.append(rfigs.tau_vs_tw(panels, fig_dir / "campaign_cells_tau.png"))
    out.append(cfigs.exponents(cells, fig_dir / "campaign_exponents.png"))
    # beta(phi_s) and alpha(phi_s), the paper's Fig. 3 read as exponents, when cells differ in
    # phi_s (the fig3 campaign's compactions)
    rows = [{"phi_s": c.get("phi_s_mean"), "phi_s_sem": c.get("phi_s_sem"),
             **{k: c.get(f"{k}_mean") for k in ("alpha", "beta")},
             **{f"{k}_sem": c.get(f"{k}_sem") for k in ("alpha", "beta")}} for c in cells]
    phis = {round(r["phi_s"], 3) for r in rows if r["phi_s"] is not None}
    if len(phis) > 1:
        out.append(fit_figures.exponents_vs_phi(rows, fig_dir / "campaign_exponents_phi.png"))
    if numbers["paired"]:
        out.append(cfigs.paired_effects(numbers["paired"], fig_dir / "campaign_paired.png"))
    out.append(cfigs.tau_vs_F(cells, fig_dir / "campaign_tau_vs_F.png"))
    # each cell as any set of packs draws itself: F(t_w), tau(t_w), phi(n) with their bands
    for c in cells:
        mine = list(packs[c["name"]].values())
        if mine:
            out += pack_set.figures(fig_dir / c["name"], mine, [p.fit for p in mine],
                                    {"members": c["members"], "stage": mine[0].stage})
    return out


def _table(head: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    return scroll(table_html(head, rows, "members"))


def _pm(block: Mapping[str, Any], name: str, prefix: str = "") -> str:
    return mean_sem(block.get(f"{prefix}{name}_mean"), block.get(f"{prefix}{name}_sem"))


def cells_html(cells: Sequence[Mapping[str, Any]]) -> str:
    head = ("cell", "packs (passing)", "φ_s", "β", "α", "F", "x", "β all packs",
            "β within lags (τ left out)", "β by decade (passing)", "pooled probe β", "decks")
    rows = []
    for c in cells:
        pool = c.get("pooled_probe") or {}
        dec = "; ".join(f"{d['t_w_range'][0]}–{d['t_w_range'][1]}: "
                        f"{num(d['mean'], 2)} ± {num(d['sem'], 2)} ({d['n']})"
                        for d in c["beta_by_decade"]) or "—"
        rows.append((c["name"], f"{c['n_packs']} ({c['n_passing']})", _pm(c, "phi_s"),
                     _pm(c, "beta"), _pm(c, "alpha"), _pm(c, "F_avg"), _pm(c, "x"),
                     _pm(c["all_packs"], "beta"),
                     f"{_pm(c, 'beta_within_lags')} "
                     f"({sum(c['beta_within_lags_left_out'].values())})",
                     dec,
                     num((pool.get("beta") or {}).get("value"), 3)
                     if "beta" in pool else pool.get("message", "—"),
                     ", ".join(f"{k[:8]} ×{v}" for k, v in c["decks_counts"].items()) or "—"))
    return _table(head, rows)


def paired_html(paired: Sequence[Mapping[str, Any]]) -> str:
    head = ("knob − base", "pairs", "Δβ", "Δα", "Δτ(t_w=10)", "Δτ(t_w=50)", "Δln τ(50)",
            "ΔF (t_w ≥ 50)", "ΔF(> 1 nm) (t_w ≥ 50)", "cost ×")

    def cell(p: Mapping[str, Any], name: str) -> str:
        # a difference over fewer pairs than the row's (a late tau some pack lacks) says so
        n = p.get(f"d_{name}_n")
        ci = p.get(f"d_{name}_ci95")
        text = _pm(p, name, "d_") + (f" ({n} pairs)" if n is not None and n != p["n_pairs"]
                                     else "")
        if ci:
            text += f" [{num(ci[0], 2)}, {num(ci[1], 2)}]"
        # resolved: the Student-t interval excludes 0, the effect stands out of the chaos
        return text + " resolved" if p.get(f"d_{name}_resolved") else text

    rows = [(f"{p['cell']} − {p['base']}", str(p["n_pairs"]),
             *(cell(p, n) for n in ("beta", "alpha", "tau10", "tau50", "ln_tau50", "F_late",
                                    "F1nm_late")),
             num(p.get("cost_ratio"), 3)) for p in paired]
    return _table(head, rows)


def tau_vs_F_html(cells: Sequence[Mapping[str, Any]]) -> str:
    scales = list((cells[0].get("tau_vs_F") or {}).keys()) if cells else []
    head = ("cell", *(f"γ of {s}: packs' mean [95 %]; pooled" for s in scales))
    rows = []
    for c in cells:
        row = [c["name"]]
        for s in scales:
            b = (c.get("tau_vs_F") or {}).get(s) or {}
            if b.get("gamma") is None:
                row.append(b.get("message") or "—")
                continue
            ci = b.get("gamma_packs_ci95") or [None, None]
            per = ", ".join(num(g, 2) for g in b.get("gamma_per_pack") or [])
            row.append(f"{num(b.get('gamma_packs_mean'), 3)} [{num(ci[0], 3)}, "
                       f"{num(ci[1], 3)}] (packs: {per}); pooled {num(b['gamma'], 3)} "
                       f"± {num(b['gamma_err'], 2)}, χ²_red {num(b['reduced_chi2'], 2)}")
        rows.append(row)
    return _table(head, rows)


def _set_caption(f: Path) -> str:
    what = {"replicas_yield_fraction.png": "the yield fraction F per gentle tap",
            "replicas_fit_tau_tw.png": "tau(t_w)",
            "replicas_compaction.png": "the compaction phi(n)"}.get(f.name, f.stem)
    return f"cell {f.parent.name}: {what}, every pack and the mean ± sem over packs"


def write_page(path: Path, numbers: Mapping[str, Any], figs: Sequence[Path]) -> Path:
    """Write the campaign's page to ``path`` (figures embedded); returns ``path``."""
    notes = []
    for c in numbers["cells"]:
        if c["mixes_decks"]:
            notes.append(f"cell {c['name']} mixes records of different decks "
                         f"({', '.join(f'{k[:8]} ×{v}' for k, v in c['decks_counts'].items())}"
                         f"): only those on {str(c['decks_sha256'])[:8]} are pooled")
        if c["duplicates"]:
            notes.append(f"cell {c['name']}: {len(c['duplicates'])} second record(s) of a pack "
                         "that differ from the first: " + ", ".join(c["duplicates"]))
        if c.get("alpha_on_few_t_w"):
            notes.append(f"cell {c['name']}: alpha of pack(s) " + ", ".join(
                f"{k} ({n} t_w)" for k, n in c["alpha_on_few_t_w"].items())
                + " averages fewer than 3 fitted decays: a loose number, not the decay's shape")
        if c["n_packs"] < c["packs_wanted"]:
            notes.append(f"cell {c['name']}: {c['n_packs']} of {c['packs_wanted']} packs "
                         "recorded so far")
    fig_objs = [Figure(f.relative_to(path.parent / "figures"),
                       CAPTIONS.get(f.name) or _set_caption(f),
                       "campaign", base64.b64encode(f.read_bytes()).decode("ascii"))
                for f in figs]
    sections = [
        Section("Cells", anchor("cells"), intro="Means ± pack-to-pack standard errors over "
                "the packs that pass every control (null tap, gentleness, overburden, at "
                "rest), with the count of packs in brackets.", html=cells_html(
                    numbers["cells"])),
        Section("Knobs, paired by pack", anchor("paired"), intro="Pack K of a knob's cell "
                "minus pack K of its base cell, over the packs both pass: mean ± sem of the "
                "differences and their Student-t 95 % interval, marked resolved where that "
                "interval excludes 0 (the knob's effect stands out of the packs' chaos).",
                html=paired_html(numbers["paired"]) if numbers["paired"]
                else "<p>No cell names a base.</p>"),
        Section("τ against F(> s)", anchor("tau-vs-F"), intro="The trap model reads τ as "
                "the time between yields: τ ∝ 1/F. Each passing pack's exponent, their mean "
                "with its Student-t 95 % interval (the pack-to-pack scatter), and the pooled "
                "fit with a prefactor per pack (whose error sees only the scatter within the "
                "packs).", html=tau_vs_F_html(
                    numbers["cells"])),
        Section("Figures", anchor("figures"), figures=fig_objs, columns=1),
    ]
    page = Page("campaign", numbers["campaign"], Path(numbers["ledger"]),
                description=numbers.get("description", ""), notes=notes,
                headline=f"<p>{numbers['n_records']} records in the ledger.</p>",
                sections=sections)
    store.write_text_atomic(path, render(page))
    return path
