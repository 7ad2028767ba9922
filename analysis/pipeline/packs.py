"""A pack: what a set of packs (a replica set, a sweep member, a campaign cell) takes of each.

A set's numbers are over packs, whatever holds them: a run directory
(:func:`read_pack`, then :func:`with_fit`), or a ledger record that outlived its run
(:mod:`taplab.analysis.pipeline.campaign_packs`). :mod:`taplab.analysis.pipeline.pack_set`
aggregates a list of them.

From the run directory (through :class:`~taplab.workflow.rundata.RunData`): the yield
fraction of every tap of the probing stage as ``taplab analyze`` wrote it into
``summary.json`` (``sliding_fraction``, read, never recomputed here, so that the aggregate
follows whatever definition the analysis uses), phi_s where the probing starts, and the
compaction curve phi(n). From the run's ``fit.json`` (as :func:`~taplab.analysis.pipeline.fit.
fit_run` returns it): alpha, beta and tau(t_w), and the trap model's x = dsigma / (mu sigma0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis.aging import interpolate_tau
from taplab.analysis.compaction import phi_column, phi_s
from taplab.workflow import replicas
from taplab.workflow.errors import ConfigError, DataError
from taplab.workflow.layout import RunLayout
from taplab.workflow.rundata import RunData
from taplab.workflow.rundir import holder

#: Waiting times at which packs' tau are compared (a sweep's rows, a set's means).
TW_COMPARE = (10, 100)

#: Scalars of one replica averaged over the set: (key in fit.json, what it is).
SCALARS: tuple[tuple[str, str], ...] = (
    ("F_avg", "the replica's mean yield fraction over its gentle taps"),
    ("phi_s", "packing fraction when the probing (gentle) stage starts"),
    ("alpha", "stretching exponent of g(t_w, t), weighted mean over t_w"),
    ("beta", "aging exponent, tau ~ t_w^beta"),
    ("x", "trap model's dsigma / (mu sigma0), fitted to the DEM's F(t_w)"),
)


@dataclass
class Pack:
    """The numbers of one pack: its taps' yield fractions and packing, its fit, its speckle.

    Attributes
    ----------
    replica
        K of ``replica=K`` (a campaign's pack K), 0 when the pack is not one of a set.
    root
        The run directory (``None`` for a pack read from a ledger record).
    stage
        Its probing stage.
    F_t_w, F
        Waiting time (gentle taps before the tap) and yield fraction of every tap of the
        probing stage with a yield fraction (taps not analysed are left out).
    phi_s
        Packing fraction where the probing starts (as ``fit.json``'s ``phi_s``).
    phi_n, phi, column
        The compaction curve: tap numbers from 1, the packing fraction after each (``column``
        of the tap table: ``phi_bulk``, or ``phi_surface`` where the pile is too small for a
        bulk box), NaN where not measured.
    n_probe
        Tap number of the first probing tap (``None`` if the stage has no tap).
    fit
        Its ``fit.json`` (as :func:`~taplab.analysis.pipeline.fit.fit_run` returns it), or
        ``None`` when it was not fitted (``message`` says why).
    speckle
        The aging analysis of its probe, which a set pools (``None`` if not at hand).
    F_by_slip
        ``{s: F(> s)}`` per probing tap (the slip thresholds of ``taplab analyze``, in m).
    label, seed
        The pack's name in its set (``replica=2``, ``pack=2``) and preparation seed.
    """

    replica: int
    root: Path
    stage: str | None
    status: str | None
    n_particles: int | None
    F_t_w: np.ndarray
    F: np.ndarray
    phi_s: float | None
    phi_n: np.ndarray
    phi: np.ndarray
    column: str | None
    n_probe: float | None
    notes: list[str] = field(default_factory=list)
    fit: dict[str, Any] | None = None
    speckle: Any = None
    message: str | None = None
    F_by_slip: dict[float, np.ndarray] = field(default_factory=dict)
    label: str = ""
    seed: int | None = None
    read: bool = True  # False for a pack whose run could not be read (only its message)

    @property
    def controls_passed(self) -> bool | None:
        """The fit's verdict on every control (``None``: not fitted, or not checkable)."""
        return ((self.fit or {}).get("controls") or {}).get("passed")

    @property
    def F_avg(self) -> float | None:
        """Mean of F over the probing taps with a value (``None`` without any)."""
        ok = np.isfinite(self.F)
        return float(self.F[ok].mean()) if ok.any() else None


def read_pack(root: Path, stage: str | None = None) -> Pack:
    """Read one pack's yield fractions, phi_s and compaction curve from its run directory.

    Parameters
    ----------
    root
        The replica's run directory (``SET/replica=K``).
    stage
        The probing stage; default :meth:`~taplab.workflow.rundata.RunData.probing_stage`.

    Raises
    ------
    ConfigError
        While a taplab process works on the run (a replica still running is not averaged in
        half-done).
    InputError, DataError
        Without ``run.h5`` (not run yet) or with an unreadable one.
    """
    root = Path(root)
    pid = holder(RunLayout(root))
    if pid is not None:
        raise ConfigError(f"another taplab process (pid {pid}) works on {root}: the replica is "
                          "left out until it has finished")
    with RunData(root) as run:
        if not run.has_h5:
            raise DataError(f"{root}: no run.h5 (the replica has not run yet)")
        taps = run.taps
        stage = stage if stage is not None else run.probing_stage()
        summary = run.summary
        notes = list(run.notes)
    if summary.get("status") not in (None, "complete"):
        notes.append(f"{root}: status {summary.get('status')!r}: its taps so far are averaged "
                     "in (resume it with the same taplab run command)")
    return pack_of_rows(summary.get("taps", []), taps, stage, summary.get("initial"),
                        status=summary.get("status"), n_particles=summary.get("n_particles"),
                        replica=replicas.replica_of(root) or 0, label=root.name, root=root,
                        notes=notes)


def columns(rows: list[dict[str, Any]]) -> dict[str, np.ndarray]:
    """A per-tap table as columns (``None`` as NaN), as ``run.h5``'s ``/taps`` reads."""
    keys = [k for k in dict.fromkeys(k for r in rows for k in r)
            if all(not isinstance(r.get(k), dict) for r in rows)]
    out: dict[str, np.ndarray] = {}
    for k in keys:
        vals = [r.get(k) for r in rows]
        if all(isinstance(v, str) for v in vals):
            out[k] = np.asarray(vals)
        else:
            out[k] = np.asarray([np.nan if v is None else v for v in vals], float)
    return out


def pack_of_rows(rows_all: list[dict[str, Any]], taps: dict[str, np.ndarray] | None,
                 stage: str | None, initial: Any, *, status: str | None = None,
                 n_particles: int | None = None, replica: int = 0, label: str = "",
                 root: Path | None = None, notes: list[str] | None = None) -> Pack:
    """A pack from its per-tap rows (summary.json's ``taps``, or a ledger record's).

    ``taps`` is the same table as columns (``run.h5``'s ``/taps``); ``None`` builds it from
    the rows.
    """
    notes = list(notes or [])
    taps = columns(rows_all) if taps is None else taps
    rows = [t for t in rows_all if stage is not None and t.get("stage") == stage]
    idx = np.asarray([t.get("index", np.nan) for t in rows], float)
    F = np.asarray([np.nan if t.get("sliding_fraction") is None else t["sliding_fraction"]
                    for t in rows], float)
    first = float(idx.min()) if idx.size else None
    keep = np.isfinite(F)
    tw = idx - (first if first is not None else 0.0)
    if rows and not keep.any():
        notes.append(f"{label or root}: no yield fraction per tap: run `taplab analyze` first")
    col = phi_column(taps)
    phi = np.asarray(taps[col], float) if col else np.zeros(0)
    if col == "phi_bulk" and not np.isfinite(phi).any() and "phi_surface" in taps:
        # a pile too small for a bulk box: its curve is the surface one (phi_s stays as the
        # fit reports it, from the bulk column)
        col, phi = "phi_surface", np.asarray(taps["phi_surface"], float)
    return Pack(
        replica=replica, root=root, stage=stage, status=status, n_particles=n_particles,
        F_t_w=tw[keep], F=F[keep],
        phi_s=phi_s(taps, stage, initial if isinstance(initial, dict) else {})
        if stage is not None else None,
        phi_n=np.arange(1, phi.size + 1, dtype=float), phi=phi, column=col,
        n_probe=None if first is None else first, notes=notes,
        F_by_slip=slip_columns(rows, keep), label=label)


def tau_at(tab: dict, tw: float) -> float | None:
    """tau at ``tw`` of a fit's tau table (log-log interpolation; None outside its t_w)."""
    return interpolate_tau(tab.get("t_w", []), tab.get("tau", []), tw)


def sweep_row(member: Path, label: str, fit: dict) -> dict:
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


def fit_values(fit: dict[str, Any] | None) -> dict[str, Any]:
    """The scalars and tau tables of one replica's ``fit.json`` (``None`` where absent).

    Returns
    -------
    dict
        ``alpha``, ``beta``, ``x`` and the tau table ``tau`` (``{"t_w": [...], "tau": [...]}``).
    """
    fit = fit or {}
    out: dict[str, Any] = {key: (fit.get(key) or {}).get("value") for key in ("alpha", "beta")}
    out["tau"] = fit.get("tau") or {}
    out["x"] = (fit.get("trap_model") or {}).get("dsigma_over_sigma0")
    return out


def slip_columns(rows: list[dict[str, Any]], keep: np.ndarray) -> dict[float, np.ndarray]:
    """``{s: F(> s)}`` of the taps ``rows[keep]`` from their ``sliding_fraction_by_slip_m``."""
    kept = [r for r, k in zip(rows, keep, strict=True) if k]
    keys = sorted({float(s) for r in kept for s in (r.get("sliding_fraction_by_slip_m") or {})})
    return {s: np.asarray([_slip(r, s) for r in kept], float) for s in keys}


def _slip(row: dict[str, Any], s: float) -> float:
    for k, v in (row.get("sliding_fraction_by_slip_m") or {}).items():
        if float(k) == s and v is not None:
            return float(v)
    return float("nan")


def unreadable(replica: int, label: str, message: str, root: Path | None = None) -> Pack:
    """A pack whose run could not be read: a row with its message, no numbers."""
    empty = np.zeros(0)
    return Pack(replica=replica, root=root, stage=None, status=None, n_particles=None,
                F_t_w=empty, F=empty, phi_s=None, phi_n=empty, phi=empty, column=None,
                n_probe=None, message=message, label=label, read=False)


def with_fit(pack: Pack, fit: dict[str, Any] | None, speckle: Any = None,
             message: str | None = None, seed: int | None = None) -> Pack:
    """``pack`` with its fit, the speckle analysis the fit made and its seed."""
    pack.fit, pack.speckle, pack.message = fit, speckle, message
    if seed is not None:
        pack.seed = seed
    return pack


def member_row(run: Pack | None, fit: dict[str, Any] | None, replica: int,
               directory: str, seed: int | None, message: str | None) -> dict[str, Any]:
    """One pack's row of a set's ``fit.json``: its own numbers, before averaging."""
    v = fit_values(fit)
    row: dict[str, Any] = {
        "replica": replica, "dir": directory, "seed": seed,
        "status": run.status if run else None, "stage": run.stage if run else None,
        "n_particles": run.n_particles if run else None, "fitted": fit is not None,
        "n_F": int(run.F.size) if run else 0, "F_avg": run.F_avg if run else None,
        "phi_s": run.phi_s if run else None,
    }
    for key in ("alpha", "beta", "x"):
        row[key] = v[key]
    row["tau_at_tw"] = {str(t): tau_at(v["tau"], t) for t in TW_COMPARE}
    row["controls_passed"] = ((fit or {}).get("controls") or {}).get("passed")
    if message:
        row["message"] = message
    return row
