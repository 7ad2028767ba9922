"""A set of packs: its pack-to-pack means and errors, its pooled probe, its figures.

Every kind of set goes through here: a replica set (``taplab fit SET``), each member of a
sweep of replica sets, a campaign's cell (its ledger records). :func:`summarise` takes the
packs (:class:`~taplab.analysis.pipeline.packs.Pack`, however they were read) and returns
the part of a set's ``fit.json`` that does not depend on where they came from::

    members             one row per pack: its seed, status, F_avg, phi_s, alpha, beta, x,
                        tau_at_tw ("10", "100"), controls_passed, message
    F_t_w, F_mean, F_sem, F_n
                        yield fraction per tap over packs
    NAME_mean, _sem, _n for NAME in F_avg, phi_s, alpha, beta, x
    tau_t_w, tau_mean, tau_sem, tau_n
                        tau at common t_w, each pack's tau(t_w) interpolated log-log
    tau_at_tw_mean, _sem, _n
                        the same at t_w = 10, 100, keyed "10", "100"
    missing             per quantity, how many packs had no value (left out, not guessed)
    passing             the same over only the packs whose fit passed every control
    pooled_probe        alpha, beta, beta_by_decade and tau of one speckle probe over the
                        passing packs' beads together (taplab.analysis.aging.pool)

``sem = std(ddof=1) / sqrt(n)`` over the ``n`` packs with a value
(:mod:`taplab.analysis.replica_stats`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import aging
from taplab.analysis import replica_stats as rs
from taplab.analysis.figures import replicas as figs
from taplab.analysis.pipeline.fit import aging_block
from taplab.analysis.pipeline.numtext import mean_sem
from taplab.analysis.pipeline.packs import (
    SCALARS,
    TW_COMPARE,
    Pack,
    fit_values,
    member_row,
    tau_at,
)
from taplab.workflow.errors import TaplabError

FIGURES = ("replicas_yield_fraction.png", "replicas_fit_tau_tw.png", "replicas_compaction.png")


def pack_row(pack: Pack) -> dict[str, Any]:
    """The pack's row of its set's ``members``."""
    return member_row(pack, pack.fit, pack.replica, pack.label, pack.seed, pack.message)


def summarise(packs: list[Pack]) -> dict[str, Any]:
    """The set's numbers over ``packs`` (see the module's docstring for the keys)."""
    rows = [pack_row(p) for p in packs]
    readable = [p for p in packs if p.read]
    out = aggregate(rows, readable, [p.fit for p in packs])
    passed = [p for p in packs if p.controls_passed is True and p.speckle is not None]
    out["pooled_probe"] = pooled_probe([p.label for p in passed], [p.speckle for p in passed])
    return out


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


def aggregate(rows: list[dict[str, Any]], runs: list[Pack],
              fits: list[dict[str, Any] | None]) -> dict[str, Any]:
    """The pack-to-pack part of a set's ``fit.json`` from its replicas' rows and fits.

    Parameters
    ----------
    rows
        :func:`~taplab.analysis.pipeline.packs.member_row` of every pack.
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
    (:func:`~taplab.analysis.pipeline.packs.tau_at`: none outside its own range), so a
    t_w where one pack's fit failed still gets that pack's interpolated value.
    """
    grid = sorted({float(t) for tab in tables for t, v in zip(tab.get("t_w", []),
                                                              tab.get("tau", []), strict=False)
                   if t > 0 and v is not None and np.isfinite(v) and v > 0})
    xs = [np.asarray(grid, float)] * len(tables)
    ys = [np.asarray([np.nan if (v := tau_at(tab, t)) is None else v for t in grid], float)
          for tab in tables]
    return rs.curve_spread(xs, ys)


def pm(out: dict[str, Any], name: str, key: str | None = None) -> str:
    """``mean ± sem (n packs)`` of quantity ``name`` of a set's fit.json, as text."""
    mean, sem, n = (out[f"{name}_{p}"] for p in ("mean", "sem", "n"))
    if key is not None:
        mean, sem, n = mean[key], sem[key], n[key]
    return mean_sem(mean, sem, n, digits=4, missing="n/a")


def figures(fig_dir: Path, runs: list[Pack], fits: list[dict[str, Any] | None],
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
            fig_dir / FIGURES[2], n_probe=common([r.n_probe for r in curves]),
            column=common([r.column for r in curves]) or "phi"))
    return written


def common(values: list) -> Any:
    """The value all replicas share, else ``None`` (replicas of one protocol share it)."""
    distinct = {v for v in values if v is not None}
    return distinct.pop() if len(distinct) == 1 else None
