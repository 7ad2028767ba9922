"""``taplab campaign report NAME``: a campaign's numbers from its ledger alone.

Every cell is a set of packs (its records on the decks most of them share,
:func:`~taplab.analysis.pipeline.campaign_packs.by_cell`), aggregated as a replica set is
(:func:`taplab.analysis.pipeline.pack_set.summarise`): alpha, beta and beta by decade as mean
± pack-to-pack sem over the packs that pass every control (and over all), the pooled probe of
the passing packs, tau(t_w) with its band. A cell that names a ``base`` gets the paired
differences by pack (:func:`paired_block`), and every cell the trap model's tau ~ 1/F tested
at each slip scale over its packs at once (:func:`tau_vs_F_block`). The page, figures and
``report.json`` are written by :mod:`taplab.analysis.pipeline.campaign_page`.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import campaign_stats as cs
from taplab.analysis import dws
from taplab.analysis import replica_stats as rs
from taplab.analysis.aging import interpolate_tau
from taplab.analysis.pipeline import campaign_page
from taplab.analysis.pipeline.campaign_packs import CellRecords, by_cell, pack_of_record
from taplab.analysis.pipeline.fit import fmt
from taplab.analysis.pipeline.numtext import mean_sem
from taplab.analysis.pipeline.pack_set import summarise, tau_common
from taplab.analysis.pipeline.packs import Pack, fit_values
from taplab.workflow import campaign as cp
from taplab.workflow import ledger, store

#: Slip scales of the tau ~ 1/F test: 0 is the relative test (F itself), then F(> s).
SLIP_SCALES_M = (0.0, 1e-10, 1e-9, 1e-8)
#: Waiting times of the paired tau, and where the late F begins.
TW_PAIRED = (10, 50)
LATE_TW = 50
#: The slip scale of the paired F(> s).
PAIRED_SLIP_M = 1e-9
#: The paired differences of a knob's cell from its base (``d_NAME_*`` of ``paired``).
PAIRED_NAMES = ("beta", "alpha", "F_late", "F1nm_late",
                *(f"{q}{t}" for t in TW_PAIRED for q in ("tau", "ln_tau")))


def _over(rows: Sequence[dict[str, Any]], key: str) -> rs.Spread:
    return rs.spread([r.get(key) for r in rows])


#: Fitted t_w below which a pack's alpha is too loose to read as the decay's shape (with two,
#: a pack's 95 % interval on alpha is typically +-2: the loose fig3 member).
ALPHA_MIN_T_W = 3


def few_t_w(packs: Sequence[Pack]) -> dict[str, int]:
    """Packs whose alpha averages fewer than :data:`ALPHA_MIN_T_W` fitted decays: pack -> n."""
    out = {}
    for p in packs:
        a = (p.fit or {}).get("alpha") or {}
        if a.get("value") is not None and (a.get("n") or 0) < ALPHA_MIN_T_W:
            out[str(p.replica)] = int(a.get("n") or 0)
    return out


def decade_block(packs: Sequence[Pack]) -> list[dict[str, Any]]:
    """beta within each decade of t_w, mean ± sem over ``packs`` (their fits' values)."""
    table: dict[tuple[int, int], list[float | None]] = {}
    for p in packs:
        for d in (p.fit or {}).get("beta_by_decade") or []:
            table.setdefault(tuple(d["t_w_range"]), []).append(d.get("value"))
    out = []
    for rng in sorted(table):
        s = rs.spread(table[rng])
        out.append({"t_w_range": list(rng), "mean": s.mean, "sem": s.sem, "n": s.n})
    return out


def within_lags_block(packs: Sequence[Pack]) -> dict[str, Any]:
    """beta without the tau beyond their t_w's longest lag (extrapolated decays), mean ± sem
    over ``packs``, and how many tau each pack left out: the control on the late decades."""
    fits = [(p.fit or {}).get("beta_within_lags") or {} for p in packs]
    out = rs.spread([f.get("value") for f in fits]).keys("beta_within_lags")
    out["beta_within_lags_left_out"] = {str(p.replica): len(f.get("t_w_left_out") or [])
                                        for p, f in zip(packs, fits, strict=True)}
    return out


def _tau_tables(packs: Sequence[Pack]) -> list[dict[str, Any]]:
    return [fit_values(p.fit)["tau"] for p in packs if p.fit is not None]


def tau_vs_F_block(packs: Sequence[Pack]) -> dict[str, Any]:
    """The exponent of tau against F(> s) pooled over ``packs``, for each slip scale."""
    out = {}
    for s in SLIP_SCALES_M:
        data = []
        for p in packs:
            tab = fit_values(p.fit)["tau"]
            F = p.F if s == 0 else p.F_by_slip.get(s)
            if F is None or not tab.get("t_w"):
                continue
            data.append((tab["t_w"], tab["tau"], tab["tau_err"], p.F_t_w, F))
        key = "F" if s == 0 else f"F(>{s:g} m)"
        out[key] = {"slip_m": s, **cs.tau_vs_F_pooled(data).as_dict()}
    return out


def cell_block(cell: cp.Cell, recs: CellRecords, packs: list[Pack]) -> dict[str, Any]:
    """A cell's numbers over its pooled records' packs."""
    summary = summarise(packs) if packs else {}
    rows = summary.get("members", [])
    ok = [r for r in rows if r.get("controls_passed") is True]
    passing = [p for p in packs if p.controls_passed is True]
    tau = tau_common(_tau_tables(passing))
    block: dict[str, Any] = {
        "name": cell.name, "base": cell.base, "protocol": cell.protocol,
        "member": cell.member, "knobs": cell.knobs, "packs_wanted": cell.packs,
        "n_packs": len(packs), "n_passing": len(passing),
        "packs": [p.replica for p in packs], "passing": [p.replica for p in passing],
        "failed": [p.replica for p in packs if p.controls_passed is False],
        "decks_sha256": recs.decks, "decks_counts": recs.decks_counts,
        "mixes_decks": recs.mixed,
        "records_on_other_decks": [str(r.path) for r in recs.others],
        "duplicates": [str(r.path) for r in recs.duplicates],
    }
    for name in ("beta", "alpha", "x", "phi_s", "F_avg"):
        spread = _over(ok, name)
        block.update(spread.keys(name))
        block[f"{name}_ci95"] = cs.t_interval(spread)
    # alpha over the passing packs whose alpha averages enough decays to be the decay's shape
    loose = few_t_w(passing)
    well = _over([r for r in ok if str(r.get("replica")) not in loose], "alpha")
    block.update(well.keys("alpha_well_fitted"))
    block["alpha_well_fitted_ci95"] = cs.t_interval(well)
    block["all_packs"] = {k: v for name in ("beta", "alpha", "x", "phi_s", "F_avg")
                          for k, v in _over(rows, name).keys(name).items()}
    block.update(within_lags_block(passing))
    block["beta_by_decade"] = decade_block(passing)
    block["beta_by_decade_all_packs"] = decade_block(packs)
    block["tau"] = {"t_w": tau.x.tolist(), "mean": tau.mean.tolist(),
                    "sem": tau.sem.tolist(), "n": tau.n.tolist()}
    block["pooled_probe"] = summary.get("pooled_probe")
    block["tau_vs_F"] = tau_vs_F_block(passing)
    block["particle_steps_mean"] = rs.spread(
        [r.particle_steps for r in recs.pooled]).mean
    block["members"] = rows
    block["alpha_on_few_t_w"] = loose
    return block


def _pack_numbers(p: Pack) -> dict[str, float | None]:
    v = fit_values(p.fit)
    late = cs.mean_after(p.F_t_w, p.F, LATE_TW)
    slip = p.F_by_slip.get(PAIRED_SLIP_M)
    out: dict[str, float | None] = {
        "beta": v["beta"], "alpha": v["alpha"], "F_late": late,
        "F1nm_late": None if slip is None else cs.mean_after(p.F_t_w, slip, LATE_TW)}
    for t in TW_PAIRED:
        tau = interpolate_tau(v["tau"].get("t_w", []), v["tau"].get("tau", []), t)
        out[f"tau{t}"] = tau
        out[f"ln_tau{t}"] = None if tau is None else float(np.log(tau))
    return out


def probe_cost(rec: ledger.Record, base: ledger.Record) -> tuple[float, float]:
    """Particle-steps of the stages from the first one whose key differs, in both records."""
    a, b = rec.data["cost"].get("stages") or [], base.data["cost"].get("stages") or []
    first = next((i for i, (x, y) in enumerate(zip(a, b, strict=False))
                  if x.get("key") != y.get("key")), min(len(a), len(b)))
    return (sum(s.get("particle_steps", 0.0) for s in a[first:]),
            sum(s.get("particle_steps", 0.0) for s in b[first:]))


def shared_prefix_agrees(rec: ledger.Record, base: ledger.Record) -> bool:
    """Whether two records' stages with equal keys gave the same taps (one compacted pack)."""
    a, b = rec.data.get("stage_keys") or [], base.data.get("stage_keys") or []
    shared = next((i for i, (x, y) in enumerate(zip(a, b, strict=False)) if x != y),
                  min(len(a), len(b)))

    def rows(r: ledger.Record) -> list[dict[str, Any]]:
        return [t for t in r.data["taps"] if (t.get("stage_index") or 0) < shared]

    return rows(rec) == rows(base)


def paired_block(cell: cp.Cell, knob: CellRecords, base: CellRecords,
                 packs: dict[str, dict[int, Pack]]) -> dict[str, Any]:
    """Pack-by-pack differences of ``cell`` from its base over the packs both pass.

    A pair counts only if the stages the two cells share (equal stage keys) gave the same
    taps in both records: the knob then starts from the very pack the base started from.
    """
    mine, theirs = packs[cell.name], packs[base.cell]
    recs_k = {r.pack: r for r in knob.pooled}
    recs_b = {r.pack: r for r in base.pooled}
    unshared = sorted(k for k in set(recs_k) & set(recs_b)
                      if not shared_prefix_agrees(recs_k[k], recs_b[k]))
    both = sorted(k for k in set(mine) & set(theirs) if k not in unshared
                  and mine[k].controls_passed is True and theirs[k].controls_passed is True)
    nums = {k: (_pack_numbers(mine[k]), _pack_numbers(theirs[k])) for k in both}
    out: dict[str, Any] = {"cell": cell.name, "base": base.cell, "knobs": cell.knobs,
                           "n_pairs": len(both), "packs": both,
                           "pairs_any_verdict": len(set(mine) & set(theirs)),
                           "pairs_not_sharing_their_pack": unshared}
    for name in PAIRED_NAMES:
        d = cs.paired({k: a[name] for k, (a, _) in nums.items()},
                      {k: b[name] for k, (_, b) in nums.items()})
        out[f"d_{name}_mean"], out[f"d_{name}_sem"] = d["mean"], d["sem"]
        out[f"d_{name}_n"] = d["n"]  # pairs with both values: fewer than n_pairs for a late tau
        out[f"d_{name}_per_pack"] = d["per_pack"]
        out[f"d_{name}_ci95"], out[f"d_{name}_resolved"] = d["ci95"], d["resolved"]
    ratios = []
    for k in sorted(set(recs_k) & set(recs_b)):
        a, b = probe_cost(recs_k[k], recs_b[k])
        if b > 0:
            ratios.append(a / b)
    out["cost_ratio"] = float(np.mean(ratios)) if ratios else None
    out["cost_ratio_what"] = ("particle-steps of the stages the knob changes (from the first "
                              "whose key differs), the knob's over the base's, mean over packs")
    return out


def report_numbers(name: str, ledger_root: Path, np_ranks: int = 1,
                   probe: dws.ProbeVolume | None = None, optics: dws.Optics | None = None
                   ) -> dict[str, Any]:
    """The numbers of ``taplab campaign report NAME`` (``cells``, ``paired``), and packs.

    ``probe`` and ``optics``, when given, are applied to every pack's rest states instead of
    the probe its record was fitted with (:func:`~taplab.analysis.pipeline.campaign_packs.
    pack_of_record`).
    """
    camp = cp.read(name)
    records = ledger.read_records(ledger_root, camp.name)
    cells, split, packs = [], {}, {}
    for c in camp.cells:
        today = ledger.decks_digest(camp.base_protocol(c), np_ranks)
        split[c.name] = by_cell(records, c.name, today, ledger.mesh_digest(camp.base_protocol(c)))
        packs[c.name] = {r.pack: pack_of_record(r, probe=probe, optics=optics)
                         for r in split[c.name].pooled}
        cells.append(cell_block(c, split[c.name], list(packs[c.name].values())))
        cells[-1]["notes"] = [n for p in packs[c.name].values() for n in p.notes]
    paired = [paired_block(c, split[c.name], split[c.base], packs)
              for c in camp.cells if c.base is not None]
    return {"campaign": camp.name, "description": camp.description,
            "ledger": str(Path(ledger_root) / camp.name), "n_records": len(records),
            "probe": "each record's own" if probe is None else {
                "relative_height": probe.relative_height, "thickness_d": probe.thickness_d,
                "wall_margin_d": probe.wall_margin_d},
            "optics": "each record's own" if optics is None else optics.as_dict(),
            "cells": cells, "paired": paired, "_packs": packs}


def describe(out: dict[str, Any]) -> list[str]:
    """The lines ``taplab campaign report`` prints."""
    lines = [f"campaign {out['campaign']}: {out['n_records']} records ({out['ledger']})"]
    for c in out["cells"]:
        lines.append(f"  {c['name']}: {c['n_passing']} of {c['n_packs']} packs pass every "
                     f"control; beta = {_pm(c, 'beta')}, alpha = {_pm(c, 'alpha')}, "
                     f"F = {_pm(c, 'F_avg')}"
                     + ("  (mixes decks: " + ", ".join(f"{k[:8]} x{v}" for k, v in
                                                       c["decks_counts"].items()) + ")"
                        if c["mixes_decks"] else "")
                     + (f"  ({len(c['duplicates'])} second record(s) of a pack that differ: "
                        "not pooled)" if c["duplicates"] else "")
                     + (f"  (alpha of {len(c['alpha_on_few_t_w'])} pack(s) from fewer than "
                        f"{ALPHA_MIN_T_W} t_w; without them "
                        f"{_pm(c, 'alpha_well_fitted')})" if c.get("alpha_on_few_t_w")
                        else ""))
    for p in out["paired"]:
        lines.append(f"  {p['cell']} - {p['base']} over {p['n_pairs']} pairs: "
                     f"d_beta = {_pmd(p, 'beta')}, d_alpha = {_pmd(p, 'alpha')}, "
                     f"d_F(t_w >= {LATE_TW}) = {_pmd(p, 'F_late')}, cost x"
                     f"{fmt(p['cost_ratio'])}; resolved (95 % t-interval excludes 0): "
                     + (", ".join(f"d_{n}" for n in PAIRED_NAMES if p.get(f"d_{n}_resolved"))
                        or "none")
                     + (f"  (packs {p['pairs_not_sharing_their_pack']} left out: their shared "
                        "stages differ)" if p["pairs_not_sharing_their_pack"] else ""))
    return lines


def _pm(c: dict[str, Any], name: str) -> str:
    return mean_sem(c.get(f"{name}_mean"), c.get(f"{name}_sem"), c.get(f"{name}_n"),
                    missing="n/a", packs="")


def _pmd(p: dict[str, Any], name: str) -> str:
    m, s = p.get(f"d_{name}_mean"), p.get(f"d_{name}_sem")
    if m is None:
        return "n/a"
    return f"{m:+.3g} ± {fmt(s, 2)}" if s is not None else f"{m:+.3g}"


def write_report(name: str, ledger_root: Path, out_dir: Path | None = None,
                 np_ranks: int = 1, probe: dws.ProbeVolume | None = None,
                 optics: dws.Optics | None = None) -> dict[str, Any]:
    """Write ``OUT/report.json``, ``OUT/report.html`` and ``OUT/figures/*.png``.

    Returns ``{"json": numbers, "lines": printed lines, "html": path}``.
    """
    numbers = report_numbers(name, ledger_root, np_ranks, probe, optics)
    packs = numbers.pop("_packs")
    out_dir = Path(out_dir or f"campaign-{numbers['campaign']}")
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = campaign_page.figures(out_dir / "figures", numbers, packs)
    numbers["figures"] = [str(f.relative_to(out_dir)) for f in figures]
    store.write_json_atomic(out_dir / "report.json", numbers)
    html = campaign_page.write_page(out_dir / "report.html", numbers, figures)
    return {"json": store.jsonable(numbers), "lines": describe(numbers), "html": html}
