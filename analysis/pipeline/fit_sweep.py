"""``taplab fit SWEEP``: every member of a sweep fitted, and the figures over several phi_s.

The paper's Fig. 3 is tau(t_w) at several packing fractions phi_s, each prepared by its own
compaction. A protocol that sweeps the number of strong taps (``fig3-aging``) runs one
directory per value; this module fits each of them as ``taplab fit RUN`` does, then writes
``SWEEP/fit.json`` (one row per member: phi_s, alpha, beta with intervals, tau at common
waiting times and the trap model's x) and the figures ``SWEEP/figures/fit_tau_tw.png``
(Fig. 3), ``fit_compaction.png`` (Fig. 1) and ``fit_exponents.png`` (alpha and beta against
phi_s, with the experiment's values).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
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
from taplab.workflow import store, sweeps
from taplab.workflow.errors import InputError, TaplabError

#: Waiting times at which the members' tau are compared.
TW_COMPARE = (10, 100)


def fit_sweep(root: str | Path, options: FitOptions | None = None,
              progress: Callable[[str], None] | None = None) -> dict:
    """Fit every member of a sweep directory and write its ``fit.json`` and figures.

    Parameters
    ----------
    root
        The sweep directory; its members are :func:`taplab.workflow.sweeps.members`.
    options
        How each member is fitted (``compare`` must be empty: the members are the
        comparison).
    progress
        Called with each line worth showing (a member started, its results, its failure).

    Returns
    -------
    dict
        What was written to ``root/fit.json``.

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
    members = sweeps.members(root)
    if not members:
        raise InputError("RUN", str(root), "a sweep directory holding run directories")
    one = dataclasses.replace(opts, compare=())
    rows, fits, fitted, failed = [], [], [], []
    for member in members:
        say(f"== {member}")
        try:
            fit = fit_run(member, one)
        except TaplabError as exc:
            # One member too short for a fit must not hide the others' results.
            say(f"  not fitted: {exc}")
            failed.append({"run": str(member), "label": sweeps.label(member),
                           "message": str(exc)})
            continue
        for line in describe(fit):
            say(line)
        fits.append(fit)
        fitted.append(member)
        rows.append(member_row(member, sweeps.label(member), fit))
    if not rows:
        raise InputError("RUN", str(root), "a sweep with at least one member that can be "
                         f"fitted; none could: {failed[0]['message']}")
    out: dict = {"sweep": str(root), "members": rows, "not_fitted": failed,
                 "phi_s_range": _range([r["phi_s"] for r in rows])}
    out["figures"] = [] if not opts.figures else [
        str(p.relative_to(root)) for p in _figures(root, fitted, fits, rows)]
    store.write_json_atomic(root / FIT_JSON, out)
    return out


def describe_sweep(out: dict) -> list[str]:
    """The lines ``taplab fit SWEEP`` prints at the end (``out`` as :func:`fit_sweep` returns)."""
    rows = out["members"]
    lines = [f"sweep fit: {len(rows)} runs, phi_s "
             + ", ".join(fmt(r["phi_s"], 4) for r in rows)
             + f" -> {Path(out['sweep']) / FIT_JSON}"]
    for r in rows:
        lines.append(f"  {r['label']}: phi_s = {fmt(r['phi_s'], 4)}, "
                     f"beta = {fmt(r['beta'])}, alpha = {fmt(r['alpha'])}, "
                     f"x = {fmt(r['dsigma_over_sigma0'])}, tau at t_w = "
                     + ", ".join(f"{k}: {fmt(v)}" for k, v in r["tau_at_tw"].items()))
    return lines


def member_row(member: Path, label: str, fit: dict) -> dict:
    """The row of ``SWEEP/fit.json`` of one member from its own fit (as :func:`fit_run` returns).

    phi_s, alpha and beta with their 95 % intervals, how many tau were measured and how many
    lie beyond the longest lag, tau at :data:`TW_COMPARE`, and the trap model's x.
    """
    trap = fit.get("trap_model", {})
    row = {"run": str(member), "label": label, "phi_s": fit.get("phi_s"),
           "n_rest_states": fit.get("n_rest_states"),
           "dsigma_over_sigma0": trap.get("dsigma_over_sigma0"),
           "dsigma_over_sigma0_ci95": trap.get("dsigma_over_sigma0_ci95")}
    for key in ("alpha", "beta"):
        b = fit.get(key) or {}
        row[key] = b.get("value")
        row[f"{key}_ci95"] = b.get("ci95")
    tab = fit.get("tau", {})
    row["n_tau"] = len(tab.get("t_w", []))
    row["n_tau_beyond_longest_lag"] = sum(
        1 for tau, lag in zip(tab.get("tau", []), tab.get("max_lag", []), strict=False)
        if tau > lag)
    # tau at common waiting times: the paper finds tau(t_w) "rather insensitive to phi_s"
    row["tau_at_tw"] = {str(t): tau_at(tab, t) for t in TW_COMPARE}
    return row


def tau_at(tab: dict, tw: float) -> float | None:
    """tau at ``tw`` by log-log interpolation of the measured tau(t_w); None outside them."""
    t = np.asarray(tab.get("t_w", []), float)
    tau = np.asarray(tab.get("tau", []), float)
    ok = (t > 0) & np.isfinite(tau) & (tau > 0)
    t, tau = t[ok], tau[ok]
    if t.size == 0 or not t.min() <= tw <= t.max():
        return None
    order = np.argsort(t)
    return float(np.exp(np.interp(np.log(tw), np.log(t[order]), np.log(tau[order]))))


def _figures(root: Path, members: list[Path], fits: list[dict], rows: list[dict]) -> list[Path]:
    fig_dir = root / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    written = []
    curves = [tau_curve(f, f"{r['label']}, $\\phi_s$ = {fmt(r['phi_s'], 3)}")
              for f, r in zip(fits, rows, strict=True) if "tau" in f]
    if any(t > 0 for c in curves for t in c["t_w"]):
        written.append(fit_figures.tau_vs_tw(curves, fig_dir / "fit_tau_tw.png"))
    comp = [c for m, r in zip(members, rows, strict=True)
            if (c := compaction_curve_of(m, r["label"])) is not None]
    if comp:
        written.append(fit_figures.compaction(comp, fig_dir / "fit_compaction.png"))
    written.append(fit_figures.exponents_vs_phi(rows, fig_dir / "fit_exponents.png"))
    return written


def _range(values: list) -> list[float] | None:
    v = [x for x in values if x is not None]
    return [min(v), max(v)] if v else None

