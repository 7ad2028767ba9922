"""``taplab fit SWEEP`` of a sweep run with ``--replicas N``: every member is a replica set.

Each member ``SWEEP/KEY=VALUE/`` is fitted by
:func:`~taplab.analysis.pipeline.fit_replicas.fit_replica_set` (its replicas one by one, then
its own aggregated ``fit.json``); ``SWEEP/fit.json`` then holds one row per member with the
keys of a plain sweep's rows (:mod:`taplab.analysis.pipeline.fit_sweep`) read as the means over
its packs, each with its ``*_sem`` and ``*_n`` (``phi_s``, ``alpha``, ``beta``,
``dsigma_over_sigma0``, ``F_avg``, ``tau_at_tw``). Figures: the members' mean tau(t_w)
(``fit_tau_tw.png``), their mean phi(n) (``fit_compaction.png``) and alpha, beta against
phi_s with pack-to-pack error bars (``fit_exponents.png``). Each row's ``passing`` holds the
same means over only the member's packs that passed every control, and ``passing_pooled`` the
means over all such packs of the sweep.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import replica_stats as rs
from taplab.analysis.figures import fit as fit_figures
from taplab.analysis.pipeline.fit import FIT_JSON, FitOptions, fmt
from taplab.analysis.pipeline.fit_replicas import fit_replica_set, pm
from taplab.analysis.pipeline.fit_sweep import describe_sweep
from taplab.analysis.pipeline.packs import read_pack
from taplab.workflow import replicas, store, sweeps
from taplab.workflow.errors import InputError, TaplabError

#: Row key of a plain sweep -> quantity of a replica set's fit.json.
ROW_KEYS = {"phi_s": "phi_s", "alpha": "alpha", "beta": "beta", "dsigma_over_sigma0": "x",
            "F_avg": "F_avg"}


def fit_replica_sweep(root: str | Path, options: FitOptions | None = None,
                      progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Fit every replica set of a sweep and write the sweep's ``fit.json`` and figures.

    Parameters
    ----------
    root
        The sweep directory; its members are :func:`taplab.workflow.sweeps.replica_sets`.
    options, progress
        As for :func:`~taplab.analysis.pipeline.fit_replicas.fit_replica_set`.

    Returns
    -------
    dict
        What was written to ``root/fit.json``.

    Raises
    ------
    InputError
        Without replica sets, or when none of them can be fitted.
    """
    root = Path(root)
    opts = options or FitOptions()
    say = progress or (lambda _line: None)
    sets = sweeps.replica_sets(root)
    if not sets:
        raise InputError("RUN", str(root), "a sweep directory holding replica sets")
    rows, failed, passed = [], [], []
    for member in sets:
        say(f"=== {member}")
        try:
            out = fit_replica_set(member, opts, lambda line: say("  " + line))
        except TaplabError as exc:
            say(f"  not fitted: {exc}")
            failed.append({"run": str(member), "label": sweeps.label(member),
                           "message": str(exc)})
            continue
        rows.append(row(member, out))
        passed += [{**m, "pack": f"{sweeps.label(member)}/{m['dir']}"} for m in out["members"]
                   if m.get("controls_passed") is True]
    if not rows:
        raise InputError("RUN", str(root), "a sweep with at least one replica set that can "
                         f"be fitted; none could: {failed[0]['message']}")
    phis = [r["phi_s"] for r in rows if r["phi_s"] is not None]
    doc: dict[str, Any] = {"sweep": str(root), "replicas": [r["replicas"] for r in rows],
                           "members": rows, "not_fitted": failed,
                           "phi_s_range": [min(phis), max(phis)] if phis else None,
                           "passing_pooled": pooled(passed)}
    doc["figures"] = [] if not opts.figures else [
        str(p.relative_to(root)) for p in _figures(root / "figures", rows)]
    store.write_json_atomic(root / FIT_JSON, doc)
    return store.jsonable(doc)


def row(member: Path, out: dict[str, Any]) -> dict[str, Any]:
    """A sweep row of one replica set: a plain sweep's keys as means, with ``_sem``, ``_n``."""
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


def describe_replica_sweep(out: dict[str, Any]) -> list[str]:
    """The lines ``taplab fit SWEEP`` prints at the end of a sweep of replica sets."""
    lines = describe_sweep(out)[:1]
    for r in out["members"]:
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


def _figures(fig_dir: Path, rows: list[dict[str, Any]]) -> list[Path]:
    fig_dir.mkdir(parents=True, exist_ok=True)
    written = []
    curves = []
    for r in rows:
        c = r["tau_curve"]
        tau = np.asarray(c["tau"], float)
        ok = np.isfinite(tau)
        if not ok.any():
            continue
        err = np.nan_to_num(np.asarray(c["tau_err"], float)[ok], nan=0.0)
        curves.append({"t_w": np.asarray(c["t_w"], float)[ok], "tau": tau[ok],
                       "tau_err": err, "beta": None,
                       "label": f"{r['label']}, $\\phi_s$ = {fmt(r['phi_s'], 3)}, "
                                f"mean ± sem of {r['replicas']} packs"})
    if curves:
        written.append(fit_figures.tau_vs_tw(curves, fig_dir / "fit_tau_tw.png"))
    comp = [c for r in rows if (c := _mean_compaction(Path(r["run"]), r["label"]))]
    if comp:
        written.append(fit_figures.compaction(comp, fig_dir / "fit_compaction.png"))
    written.append(fit_figures.exponents_vs_phi(rows, fig_dir / "fit_exponents.png"))
    return written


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
