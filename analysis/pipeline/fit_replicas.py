"""``taplab fit SET``: every replica of a set fitted, and the pack-to-pack means and errors.

A replica set (``taplab run P --replicas N``, :mod:`taplab.workflow.replicas`) holds N runs
of one protocol on independent packs. :func:`fit_replica_set` fits each as ``taplab fit RUN``
does (``SET/replica=K/fit.json``), then writes ``SET/fit.json``::

    replicas            N, the replica runs found (replicas_planned: the manifest's count)
    members             one row per replica: its seed, status, F_avg, phi_s, alpha, beta,
                        x, tau_at_tw ("10", "100"), message
    not_fitted          replicas whose fit failed, with why (their F and phi_s still count)
    F_t_w               waiting times (gentle taps before the tap) of the probing taps kept
    F_mean, F_sem, F_n  yield fraction per tap (summary.json's sliding_fraction) over packs
    NAME_mean, _sem, _n for NAME in F_avg, phi_s, alpha, beta, x
    tau_t_w, tau_mean, tau_sem, tau_n
                        tau at common t_w, each replica's tau(t_w) interpolated log-log
    tau_at_tw_mean, _sem, _n
                        the same at t_w = 10, 100 (as a sweep's rows), keyed "10", "100"
    missing             per quantity, how many replicas had no value (left out, not guessed)
    passing             the same NAME_mean, _sem, _n over only the replicas whose fit.json
                        ``controls.passed`` is true (taplab.analysis.controls), with their
                        numbers (``replicas``) and those that failed or could not be checked
    pooled_probe        alpha, beta, beta_by_decade and tau of one speckle probe over the
                        passing packs' beads together (taplab.analysis.aging.pool)
    figures             SET/figures/replicas_yield_fraction.png, replicas_fit_tau_tw.png,
                        replicas_compaction.png

``sem = std(ddof=1) / sqrt(n)`` over the ``n`` replicas with a value
(:mod:`taplab.analysis.replica_stats`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import aging
from taplab.analysis import replica_stats as rs
from taplab.analysis.figures import replicas as figs
from taplab.analysis.pipeline.fit import (
    FIT_JSON,
    FitOptions,
    aging_block,
    describe,
    fit_and_analyse,
    fmt,
)
from taplab.analysis.pipeline.fit_sweep import TW_COMPARE, tau_at
from taplab.analysis.pipeline.replica_data import (
    SCALARS,
    ReplicaRun,
    fit_values,
    member_row,
    read_run,
)
from taplab.workflow import replicas, store
from taplab.workflow.errors import InputError, TaplabError

FIGURES = ("replicas_yield_fraction.png", "replicas_fit_tau_tw.png", "replicas_compaction.png")


def fit_replica_set(root: str | Path, options: FitOptions | None = None,
                    progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Fit every replica of a set and write the set's ``fit.json`` and figures.

    Parameters
    ----------
    root
        The replica set (a directory holding ``replicas.json``).
    options
        How each replica is fitted (``compare`` must be empty: the replicas are drawn
        together).
    progress
        Called with each line worth showing.

    Returns
    -------
    dict
        What was written to ``root/fit.json``.

    Raises
    ------
    InputError
        Not a replica set, no replica run yet, ``compare`` given, or no replica with a yield
        fraction or a fit.
    """
    root = Path(root)
    opts = options or FitOptions()
    say = progress or (lambda _line: None)
    if not replicas.is_set(root):
        raise InputError("RUN", str(root), "a replica set (a directory holding replicas.json, "
                         "made by taplab run --replicas N)")
    if opts.compare:
        raise InputError("--compare", [str(c) for c in opts.compare],
                         "nothing with a replica set: its replicas are drawn together")
    manifest = replicas.read_manifest(root) or {}
    seeds = {m.get("replica"): m.get("seed") for m in manifest.get("members", [])}
    dirs = replicas.runs(root)
    if not dirs:
        raise InputError("RUN", str(root), "a replica set with at least one replica run "
                         "(taplab run P --replicas N --out SET)")
    one = dataclasses.replace(opts, compare=())
    runs: list[ReplicaRun] = []
    rows, fits, not_fitted = [], [], []
    analyses: dict[Path, aging.AgingResult] = {}
    for d in dirs:
        k = replicas.replica_of(d) or 0
        say(f"== {d}")
        run = fit = message = None
        try:
            run = read_run(d, opts.stage)
            runs.append(run)
            fit, analyses[d] = fit_and_analyse(d, one)
        except TaplabError as exc:
            # one replica too short (or not run yet) must not hide the others' results
            message = str(exc)
            say(f"  not fitted: {exc}")
            not_fitted.append({"replica": k, "dir": d.name, "message": message})
        else:
            for line in describe(fit):
                say(line)
        fits.append(fit)
        rows.append(member_row(run, fit, k, d.name, seeds.get(k), message))
    out = aggregate(rows, runs, fits)
    passed = [d for d, r in zip(dirs, rows, strict=True) if r.get("controls_passed") is True]
    out["pooled_probe"] = pooled_probe([d.name for d in passed], [analyses[d] for d in passed])
    if not out["F_n"] and not any(f is not None for f in fits):
        raise InputError("RUN", str(root), "a replica set whose replicas were analysed "
                         "(taplab analyze SET) or can be fitted; none could: "
                         + (not_fitted[0]["message"] if not_fitted else "no yield fraction"))
    out = {"replica_set": str(root), "protocol": manifest.get("protocol"),
           "replicas": len(dirs), "replicas_planned": manifest.get("replicas"),
           "stage": _common([r.stage for r in runs]), **out, "not_fitted": not_fitted,
           "notes": [n for r in runs for n in r.notes]}
    out["figures"] = [] if not opts.figures else [
        str(p.relative_to(root)) for p in figures(root / "figures", runs, fits, out)]
    store.write_json_atomic(root / FIT_JSON, out)
    return store.jsonable(out)


def pooled_probe(names: list[str], results: list[aging.AgingResult]) -> dict[str, Any]:
    """One speckle probe over the given packs' analyses (:func:`taplab.analysis.aging.pool`).

    The set's ``pooled_probe``: the packs that passed every control seen as one probe of
    their beads together, which a single small window's probe is not (its tau(t_w) grows in
    bursts; docs/results.md, 2026-12-17 evening). ``alpha``, ``beta``, ``beta_by_decade``
    and ``tau`` as for one run, with the packs pooled (``replicas``, from ``names``) and the
    probe's beads (``n_particles``); with fewer than two packs, only a ``message``.
    """
    if len(results) < 2:
        return {"replicas": names, "message": "fewer than two packs pass every control: "
                "nothing pooled"}
    try:
        pooled = aging.pool(results)
    except TaplabError as exc:  # no pair of states in common
        return {"replicas": names, "message": f"not pooled: {exc}"}
    return {"replicas": names, "n_particles": int(pooled.n_particles.max()),
            **aging_block(pooled)}


def aggregate(rows: list[dict[str, Any]], runs: list[ReplicaRun],
              fits: list[dict[str, Any] | None]) -> dict[str, Any]:
    """The pack-to-pack part of a set's ``fit.json`` from its replicas' rows and fits.

    Parameters
    ----------
    rows
        :func:`~taplab.analysis.pipeline.replica_data.member_row` of every replica.
    runs
        The replicas whose run could be read (their F per tap).
    fits
        Every replica's fit (``None`` where it failed), in the order of ``rows``.
    """
    F = rs.curve_spread([r.F_t_w for r in runs], [r.F for r in runs])
    out: dict[str, Any] = {"members": rows, "F_t_w": F.x.tolist(), "F_mean": F.mean.tolist(),
                           "F_sem": F.sem.tolist(), "F_n": F.n.tolist()}
    values: dict[str, list] = {name: [r[name] for r in rows] for name, _ in SCALARS}
    out.update(rs.summarise(values))
    tau = tau_common([fit_values(f)["tau"] for f in fits if f is not None])
    out["tau_t_w"] = tau.x.tolist()
    out["tau_mean"] = tau.mean.tolist()
    out["tau_sem"] = tau.sem.tolist()
    out["tau_n"] = tau.n.tolist()
    out.update(tau_at_keys(rows))
    values.update({f"tau_at_tw[{t}]": [r["tau_at_tw"][str(t)] for r in rows]
                   for t in TW_COMPARE})
    out["missing"] = rs.missing(values)
    out["passing"] = passing(rows)
    return out


def passing(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Means and pack-to-pack errors over the replicas that passed every control.

    A pack that failed a control (``controls_passed`` false) or could not be checked
    (``None``) is left out and named: its exponents measure more than the taps.
    """
    ok = [r for r in rows if r.get("controls_passed") is True]
    out: dict[str, Any] = {
        "replicas": [r["replica"] for r in ok],
        "failed": [r["replica"] for r in rows if r.get("controls_passed") is False],
        "unchecked": [r["replica"] for r in rows if r.get("controls_passed") is None]}
    out.update(rs.summarise({name: [r[name] for r in ok] for name, _ in SCALARS}))
    out.update(tau_at_keys(ok))
    return out


def tau_at_keys(rows: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """``tau_at_tw_mean``, ``_sem``, ``_n`` over ``rows``, keyed by t_w ("10", "100")."""
    at = {str(t): rs.spread([r["tau_at_tw"][str(t)] for r in rows]) for t in TW_COMPARE}
    return {f"tau_at_tw_{part}": {t: getattr(s, part) for t, s in at.items()}
            for part in ("mean", "sem", "n")}


def tau_common(tables: list[dict[str, Any]]) -> rs.CurveSpread:
    """Mean and sem of tau over packs at every t_w > 0 that any pack measured.

    Each pack's tau(t_w) is interpolated log-log at those t_w
    (:func:`~taplab.analysis.pipeline.fit_sweep.tau_at`: none outside its own range), so a
    t_w where one pack's fit failed still gets that pack's interpolated value.
    """
    grid = sorted({float(t) for tab in tables for t, v in zip(tab.get("t_w", []),
                                                              tab.get("tau", []), strict=False)
                   if t > 0 and v is not None and np.isfinite(v) and v > 0})
    xs = [np.asarray(grid, float)] * len(tables)
    ys = [np.asarray([np.nan if (v := tau_at(tab, t)) is None else v for t in grid], float)
          for tab in tables]
    return rs.curve_spread(xs, ys)


def describe_replica_set(out: dict[str, Any]) -> list[str]:
    """The lines ``taplab fit SET`` prints at the end (``out`` as :func:`fit_replica_set`)."""
    n = out["replicas"]
    lines = [f"replica set: {n} packs -> {Path(out['replica_set']) / FIT_JSON}"]
    for name, what in SCALARS:
        lines.append(f"  {name} = {pm(out, name)}  ({what})")
    tau = ", ".join(f"{t}: {pm(out, 'tau_at_tw', t)}" for t in out["tau_at_tw_mean"])
    lines.append(f"  tau at t_w = {tau}")
    p = out.get("passing")
    if p is not None:
        left = ", ".join(f"replica={k}" for k in p["failed"] + p["unchecked"])
        n_ok = len(p["replicas"])
        lines.append(f"  over the {n_ok} pack{'' if n_ok == 1 else 's'} passing every control"
                     + (f" (left out: {left})" if left else "") + ": "
                     + ", ".join(f"{name} = {pm(p, name)}" for name in ("beta", "alpha", "x"))
                     if p["replicas"] else "  no pack passed every control (see each "
                     "replica's fit.json 'controls')")
    pool = out.get("pooled_probe") or {}
    if "beta" in pool:
        beta = pool["beta"].get("value")
        lines.append(f"  one probe over the passing packs ({', '.join(pool['replicas'])}; "
                     f"{pool['n_particles']} beads): beta = {fmt(beta)}, by decade "
                     + "; ".join(fmt(b["value"]) for b in pool["beta_by_decade"]))
    if out["not_fitted"]:
        lines.append("  not fitted: " + ", ".join(f"replica={m['replica']}"
                                                  for m in out["not_fitted"]))
    if out["missing"]:
        lines.append("  replicas without a value (left out): " + ", ".join(
            f"{k} {v}" for k, v in out["missing"].items()))
    return lines


def pm(out: dict[str, Any], name: str, key: str | None = None) -> str:
    """``mean ± sem (n packs)`` of quantity ``name`` of a set's fit.json, as text."""
    mean, sem, n = (out[f"{name}_{p}"] for p in ("mean", "sem", "n"))
    if key is not None:
        mean, sem, n = mean[key], sem[key], n[key]
    if mean is None:
        return "n/a"
    return f"{fmt(mean, 4)} ± {fmt(sem, 2)} ({n} packs)" if sem is not None \
        else f"{fmt(mean, 4)} (1 pack)"


def figures(fig_dir: Path, runs: list[ReplicaRun], fits: list[dict[str, Any] | None],
            out: dict[str, Any]) -> list[Path]:
    """F(t_w), tau(t_w) and phi(n) of the set, with pack-to-pack bands; the paths written."""
    fig_dir.mkdir(parents=True, exist_ok=True)
    written = []
    F = rs.curve_spread([r.F_t_w for r in runs], [r.F for r in runs])
    written.append(figs.yield_fraction(
        [(f"replica {r.replica}", r.F_t_w, r.F) for r in runs], F, fig_dir / FIGURES[0],
        title=f"{len(runs)} packs, probing stage {out.get('stage')!r}"))
    packs = [(f"replica {r['replica']}", np.asarray(v["t_w"], float),
              np.asarray(v["tau"], float))
             for r, f in zip(out["members"], fits, strict=True) if f is not None
             for v in [fit_values(f)["tau"]] if v.get("t_w")]
    tabs = [fit_values(f)["tau"] for f in fits if f is not None]
    written.append(figs.tau_vs_tw([("DEM", packs, tau_common(tabs))], fig_dir / FIGURES[1]))
    curves = [r for r in runs if r.phi.size]
    if curves:
        phi = rs.curve_spread([r.phi_n for r in curves], [r.phi for r in curves])
        written.append(figs.compaction(
            [(f"replica {r.replica}", r.phi_n, r.phi) for r in curves], phi,
            fig_dir / FIGURES[2], n_probe=_common([r.n_probe for r in curves]),
            column=_common([r.column for r in curves]) or "phi"))
    return written


def _common(values: list) -> Any:
    """The value all replicas share, else ``None`` (replicas of one protocol share it)."""
    distinct = {v for v in values if v is not None}
    return distinct.pop() if len(distinct) == 1 else None
