"""``taplab fit SWEEP``: every member of a sweep fitted, and the figures over several phi_s.

The paper's Fig. 3 is tau(t_w) at several packing fractions phi_s, each prepared by its own
compaction. A protocol that sweeps the number of strong taps (``fig3-aging``) runs one
directory per value. A member is a set of packs: one run, or a replica set
(``--replicas N``), fitted as ``taplab fit RUN`` or ``taplab fit SET`` fits it
(:func:`taplab.analysis.pipeline.fit_replicas.fit_replica_set`, whose numbers over packs are
:func:`taplab.analysis.pipeline.pack_set.summarise`'s, as a campaign cell's are).

``SWEEP/fit.json`` holds one row per member. A run's row (:func:`~taplab.analysis.pipeline.
packs.sweep_row`): phi_s, alpha and beta with their 95 % intervals, tau at common waiting
times and the trap model's x. A replica set's row: the same keys as the means over its packs,
each with its ``*_sem`` and ``*_n``, its ``passing`` means over the packs that passed every
control, and the sweep's ``passing_pooled`` means over all such packs. Figures:
``fit_tau_tw.png`` (Fig. 3), ``fit_compaction.png`` (Fig. 1) and ``fit_exponents.png``
(alpha and beta against phi_s, with the experiment's values).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import replica_stats as rs
from taplab.analysis.figures import fit as fit_figures
from taplab.analysis.pipeline.fit import (
    FIT_JSON,
    FitOptions,
    compaction_curve_of,
    describe,
    fit_run,
    fmt,
    tau_curve,
)
from taplab.analysis.pipeline.fit_replicas import fit_replica_set
from taplab.analysis.pipeline.pack_set import pm
from taplab.analysis.pipeline.packs import TW_COMPARE, read_pack, sweep_row, tau_at
from taplab.workflow import replicas, store, sweeps
from taplab.workflow.errors import InputError, TaplabError

__all__ = ["TW_COMPARE", "describe_sweep", "fit_sweep", "tau_at"]

#: Row key of a run's row -> quantity of a replica set's fit.json.
ROW_KEYS = {"phi_s": "phi_s", "alpha": "alpha", "beta": "beta", "dsigma_over_sigma0": "x",
            "F_avg": "F_avg"}


def fit_sweep(root: str | Path, options: FitOptions | None = None,
              progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Fit every member of a sweep directory and write its ``fit.json`` and figures.

    Parameters
    ----------
    root
        The sweep directory: its members are runs (:func:`taplab.workflow.sweeps.members`)
        or replica sets (:func:`taplab.workflow.sweeps.replica_sets`).
    options
        How each pack is fitted (``compare`` must be empty: the members are the comparison).
    progress
        Called with each line worth showing (a member started, its results, its failure).

    Raises
    ------
    InputError
        With ``compare`` given, without members, or when no member can be fitted.
    """
    root = Path(root)
    opts = options or FitOptions()
    say = progress or (lambda _line: None)
    if opts.compare:
        raise InputError("--compare", [str(c) for c in opts.compare],
                         "nothing with a sweep directory: its members are drawn together")
    sets = sweeps.replica_sets(root)
    members = sets or sweeps.members(root)
    if not members:
        raise InputError("RUN", str(root), "a sweep directory holding run directories or "
                         "replica sets")
    one = dataclasses.replace(opts, compare=())
    rows, fits, failed, passed = [], [], [], []
    for member in members:
        say(f"{'===' if sets else '=='} {member}")
        try:
            if sets:
                out = fit_replica_set(member, one, lambda line: say("  " + line))
            else:
                out = fit_run(member, one)
        except TaplabError as exc:
            # one member too short for a fit must not hide the others' results
            say(f"  not fitted: {exc}")
            failed.append({"run": str(member), "label": sweeps.label(member),
                           "message": str(exc)})
            continue
        if sets:
            rows.append(set_row(member, out))
            passed += [{**m, "pack": f"{sweeps.label(member)}/{m['dir']}"}
                       for m in out["members"] if m.get("controls_passed") is True]
        else:
            for line in describe(out):
                say(line)
            rows.append(sweep_row(member, sweeps.label(member), out))
        fits.append(out)
    if not rows:
        raise InputError("RUN", str(root), "a sweep with at least one member that can be "
                         f"fitted; none could: {failed[0]['message']}")
    phis = [r["phi_s"] for r in rows if r["phi_s"] is not None]
    doc: dict[str, Any] = {"sweep": str(root), "members": rows, "not_fitted": failed,
                           "phi_s_range": [min(phis), max(phis)] if phis else None}
    if sets:
        doc["replicas"] = [r["replicas"] for r in rows]
        doc["passing_pooled"] = pooled(passed)
    doc["figures"] = [] if not opts.figures else [
        str(p.relative_to(root)) for p in _figures(root / "figures", rows, fits, bool(sets))]
    store.write_json_atomic(root / FIT_JSON, doc)
    return store.jsonable(doc)


def set_row(member: Path, out: dict[str, Any]) -> dict[str, Any]:
    """A sweep row of one replica set: a run's keys as means, with ``_sem`` and ``_n``."""
    r: dict[str, Any] = {"run": str(member), "label": sweeps.label(member),
                         "replicas": out["replicas"]}
    for key, name in ROW_KEYS.items():
        r[key] = out[f"{name}_mean"]
        r[f"{key}_sem"] = out[f"{name}_sem"]
        r[f"{key}_n"] = out[f"{name}_n"]
    r["tau_at_tw"] = out["tau_at_tw_mean"]
    r["tau_at_tw_sem"] = out["tau_at_tw_sem"]
    r["tau_at_tw_n"] = out["tau_at_tw_n"]
    r["tau_curve"] = {"t_w": out["tau_t_w"], "tau": out["tau_mean"], "tau_err": out["tau_sem"]}
    p = out.get("passing") or {}
    r["passing"] = {"replicas": p.get("replicas", []),
                    **{k: p.get(f"{name}_{part}") for key, name in ROW_KEYS.items()
                       for part, k in (("mean", key), ("sem", f"{key}_sem"), ("n", f"{key}_n"))}}
    return r


def pooled(packs: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over every pack of the sweep that passed every control, whatever its member.

    Pooling packs of different members assumes the quantity does not depend on what the sweep
    varies: read it beside the members' own means, never instead of them.
    """
    out: dict[str, Any] = {"packs": [p["pack"] for p in packs],
                           "phi_s_range": [min(v), max(v)] if (v := [
                               p["phi_s"] for p in packs if p["phi_s"] is not None]) else None}
    out.update(rs.summarise({name: [p[name] for p in packs]
                             for name in ("alpha", "beta", "x", "F_avg")}))
    return out


def describe_sweep(out: dict[str, Any]) -> list[str]:
    """The lines ``taplab fit SWEEP`` prints at the end (``out`` as :func:`fit_sweep` returns)."""
    rows = out["members"]
    lines = [f"sweep fit: {len(rows)} runs, phi_s "
             + ", ".join(fmt(r["phi_s"], 4) for r in rows)
             + f" -> {Path(out['sweep']) / FIT_JSON}"]
    if "replicas" not in out:
        for r in rows:
            lines.append(f"  {r['label']}: phi_s = {fmt(r['phi_s'], 4)}, "
                         f"beta = {fmt(r['beta'])}, alpha = {fmt(r['alpha'])}, "
                         f"x = {fmt(r['dsigma_over_sigma0'])}, tau at t_w = "
                         + ", ".join(f"{k}: {fmt(v)}" for k, v in r["tau_at_tw"].items()))
        return lines
    for r in rows:
        lines.append(f"  {r['label']} ({r['replicas']} packs): phi_s = {_pm(r, 'phi_s')}, "
                     f"beta = {_pm(r, 'beta')}, alpha = {_pm(r, 'alpha')}, "
                     f"x = {_pm(r, 'dsigma_over_sigma0')}, F = {_pm(r, 'F_avg')}")
        p = r.get("passing") or {}
        if p.get("replicas") is not None and len(p["replicas"]) < r["replicas"]:
            lines.append(f"    passing every control: {len(p['replicas'])} of {r['replicas']} "
                         f"packs" + (f": beta = {_pm(p, 'beta')}, alpha = {_pm(p, 'alpha')}"
                                     if p["replicas"] else ""))
    pool = out.get("passing_pooled") or {}
    if pool.get("packs"):
        lines.append(f"  pooled over the {len(pool['packs'])} packs passing every control ("
                     + ", ".join(pool["packs"]) + "): " + ", ".join(
                         f"{name} = {pm(pool, name)}" for name in ("beta", "alpha", "x")))
    return lines


def _pm(row: dict[str, Any], key: str) -> str:
    """:func:`pm` of a row's ``key`` (its mean) with ``key_sem`` and ``key_n``."""
    return pm({f"{key}_mean": row.get(key), f"{key}_sem": row.get(f"{key}_sem"),
               f"{key}_n": row.get(f"{key}_n")}, key)


def _figures(fig_dir: Path, rows: list[dict[str, Any]], fits: list[dict[str, Any]],
             sets: bool) -> list[Path]:
    fig_dir.mkdir(parents=True, exist_ok=True)
    written = []
    curves = [_set_curve(r) for r in rows] if sets else [
        tau_curve(f, f"{r['label']}, $\\phi_s$ = {fmt(r['phi_s'], 3)}")
        for f, r in zip(fits, rows, strict=True) if "tau" in f]
    curves = [c for c in curves if c is not None]
    if any(t > 0 for c in curves for t in c["t_w"]):
        written.append(fit_figures.tau_vs_tw(curves, fig_dir / "fit_tau_tw.png"))
    comp = [c for r in rows if (c := (_mean_compaction(Path(r["run"]), r["label"]) if sets
                                      else compaction_curve_of(Path(r["run"]), r["label"])))]
    if comp:
        written.append(fit_figures.compaction(comp, fig_dir / "fit_compaction.png"))
    written.append(fit_figures.exponents_vs_phi(rows, fig_dir / "fit_exponents.png"))
    return written


def _set_curve(r: dict[str, Any]) -> dict[str, Any] | None:
    c = r["tau_curve"]
    tau = np.asarray(c["tau"], float)
    ok = np.isfinite(tau)
    if not ok.any():
        return None
    err = np.nan_to_num(np.asarray(c["tau_err"], float)[ok], nan=0.0)
    return {"t_w": np.asarray(c["t_w"], float)[ok], "tau": tau[ok], "tau_err": err,
            "beta": None, "label": f"{r['label']}, $\\phi_s$ = {fmt(r['phi_s'], 3)}, "
                                   f"mean ± sem of {r['replicas']} packs"}


def _mean_compaction(member: Path, label: str) -> dict[str, Any] | None:
    """The mean phi(n) over a set's replicas, as a curve of the compaction figure."""
    runs = []
    for d in replicas.runs(member):
        try:
            runs.append(read_pack(d))
        except TaplabError:
            continue
    runs = [r for r in runs if r.phi.size]
    if not runs:
        return None
    phi = rs.curve_spread([r.phi_n for r in runs], [r.phi for r in runs])
    probes = {r.n_probe for r in runs}
    return {"n": phi.x, "phi": phi.mean, "label": f"{label}, mean of {len(runs)} packs",
            "n_probe": probes.pop() if len(probes) == 1 else None}
