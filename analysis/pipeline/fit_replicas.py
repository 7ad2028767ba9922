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

from taplab.analysis.pipeline import pack_set
from taplab.analysis.pipeline.fit import FIT_JSON, FitOptions, describe, fit_and_analyse, fmt
from taplab.analysis.pipeline.pack_set import FIGURES, figures, pm, summarise
from taplab.analysis.pipeline.packs import SCALARS, read_pack, unreadable, with_fit
from taplab.workflow import replicas, store
from taplab.workflow.errors import InputError, TaplabError

__all__ = ["FIGURES", "describe_replica_set", "fit_replica_set", "pm"]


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
    packs = []
    for d in dirs:
        k = replicas.replica_of(d) or 0
        say(f"== {d}")
        try:
            pack = read_pack(d, opts.stage)
        except TaplabError as exc:
            say(f"  not fitted: {exc}")
            packs.append(unreadable(k, d.name, str(exc), d))
            continue
        try:
            fit, res = fit_and_analyse(d, one)
        except TaplabError as exc:
            # one replica too short (or not run yet) must not hide the others' results
            say(f"  not fitted: {exc}")
            packs.append(with_fit(pack, None, None, str(exc), seeds.get(k)))
            continue
        for line in describe(fit):
            say(line)
        packs.append(with_fit(pack, fit, res, None, seeds.get(k)))
    out = summarise(packs)
    not_fitted = [{"replica": p.replica, "dir": p.label, "message": p.message}
                  for p in packs if p.fit is None]
    fits = [p.fit for p in packs]
    if not out["F_n"] and not any(f is not None for f in fits):
        raise InputError("RUN", str(root), "a replica set whose replicas were analysed "
                         "(taplab analyze SET) or can be fitted; none could: "
                         + (not_fitted[0]["message"] if not_fitted else "no yield fraction"))
    runs = [p for p in packs if p.read]
    out = {"replica_set": str(root), "protocol": manifest.get("protocol"),
           "replicas": len(dirs), "replicas_planned": manifest.get("replicas"),
           "stage": pack_set.common([r.stage for r in runs]), **out, "not_fitted": not_fitted,
           "notes": [n for r in runs for n in r.notes]}
    out["figures"] = [] if not opts.figures else [
        str(p.relative_to(root)) for p in figures(root / "figures", runs, fits, out)]
    store.write_json_atomic(root / FIT_JSON, out)
    return store.jsonable(out)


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
