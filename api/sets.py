"""Several runs from Python: :class:`RunSet` (a replica set or a sweep) and :func:`open`.

A replica set (``taplab run P --replicas N``) holds ``replicas.json`` and its packs in
``replica=K``; a sweep (a protocol with a ``sweep`` table) holds one member per swept value in
``KEY=VALUE``, each a run or, with ``--replicas``, a replica set
(:mod:`taplab.workflow.replicas`, :mod:`taplab.workflow.sweeps`).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

from taplab.analysis.pipeline.analyze import AnalyzeOptions, analyze_sweep
from taplab.analysis.pipeline.analyze_replicas import analyze_replica_set, analyze_replica_sweep
from taplab.analysis.pipeline.fit import FitOptions
from taplab.analysis.pipeline.fit_replicas import fit_replica_set
from taplab.analysis.pipeline.fit_sweep import fit_sweep
from taplab.runs import Run, as_path
from taplab.tables import options, rows_frame
from taplab.workflow import layout, replicas, sweeps
from taplab.workflow.errors import InputError
from taplab.workflow.rundata import RunData

if TYPE_CHECKING:
    import pandas as pd

REPLICAS, SWEEP = "replicas", "sweep"

WHAT_OPENS = (f"a run directory (holding {layout.PARAMS} or {layout.H5}), a replica set "
              f"(holding {replicas.MANIFEST}) or a sweep (holding KEY=VALUE run directories "
              "or replica sets)")


def open(path: str | os.PathLike[str]) -> Run | RunSet:
    """Open a run directory, a replica set or a sweep.

    Parameters
    ----------
    path
        The directory ``taplab run`` wrote (its ``--out``).

    Returns
    -------
    Run or RunSet
        A :class:`~taplab.runs.Run` for one run, a :class:`RunSet` for a replica set
        (``kind == "replicas"``) or a sweep (``kind == "sweep"``).

    Raises
    ------
    InputError
        When ``path`` is none of these (the message names it and what would do).
    """
    root = as_path(path, "path", WHAT_OPENS)
    if not root.is_dir():
        raise InputError("path", str(root), "an existing directory: " + WHAT_OPENS)
    if replicas.is_set(root):
        return RunSet(root)
    if sweeps.is_run(root) or layout.RunLayout(root).h5.is_file():
        return Run(root)
    if sweeps.members(root) or sweeps.replica_sets(root):
        return RunSet(root)
    raise InputError("path", str(root), WHAT_OPENS)


class RunSet:
    """A replica set or a sweep: its members, its ``fit.json`` and a table of its packs.

    Parameters
    ----------
    path
        The set's directory (``taplab run ... --out``).

    Attributes
    ----------
    path
        The directory.
    kind
        ``"replicas"`` or ``"sweep"``.
    """

    def __init__(self, path: str | os.PathLike[str]):
        self.path = as_path(path, "path", "a replica set or a sweep")
        if replicas.is_set(self.path):
            self.kind = REPLICAS
        elif sweeps.replica_sets(self.path) or sweeps.members(self.path):
            self.kind = SWEEP
        else:
            raise InputError("path", str(self.path), f"a replica set (holding "
                             f"{replicas.MANIFEST}) or a sweep (holding KEY=VALUE run "
                             "directories or replica sets)")

    def __repr__(self) -> str:
        return f"RunSet({str(self.path)!r}, kind={self.kind!r}, members={list(self.members)})"

    @property
    def label(self) -> str:
        """The directory's name (a sweep's member label when the set is one)."""
        return self.path.name

    @property
    def members(self) -> dict[str, Run | RunSet]:
        """The members by label, in order: ``replica=K`` runs, or a sweep's ``KEY=VALUE``
        runs or replica sets. Only members that exist are listed (a set may be half run)."""
        if self.kind == REPLICAS:
            return {p.name: Run(p) for p in replicas.runs(self.path)}
        sets = sweeps.replica_sets(self.path)
        if sets:
            return {sweeps.label(p): RunSet(p) for p in sets}
        return {sweeps.label(p): Run(p) for p in sweeps.members(self.path)}

    def runs(self) -> list[Run]:
        """Every run of the set, members of members included, in order."""
        out: list[Run] = []
        for m in self.members.values():
            out.extend(m.runs() if isinstance(m, RunSet) else [m])
        return out

    @property
    def manifest(self) -> dict[str, Any] | None:
        """A replica set's ``replicas.json`` (replicas planned, seeds), ``None`` for a sweep."""
        return replicas.read_manifest(self.path) if self.kind == REPLICAS else None

    @property
    def fit(self) -> dict[str, Any] | None:
        """The set's ``fit.json`` (pack-to-pack means and errors, or a sweep's rows), ``None``
        before :meth:`compute_fit` or ``taplab fit``."""
        return RunData(self.path, rebuild=False).fit_json() or None

    def table(self) -> pd.DataFrame:
        """One row per pack (a replica set) or per member (a sweep), from the set's fit.

        The rows of ``fit.json``'s ``members``: for a replica set each pack's ``replica``,
        ``seed``, ``status``, ``F_avg`` (mean F over its probing taps), ``phi_s``, ``alpha``,
        ``beta``, ``x``, ``tau_at_tw[10]``, ``controls_passed``, ...; for a sweep each
        member's ``label``, ``phi_s``, ``alpha``, ``beta`` and their intervals
        (``alpha_ci95[lo]``), ... A nested dict of numbers becomes ``key[sub]`` columns.

        Raises
        ------
        InputError
            When the set has not been fitted yet.
        """
        fit = self.fit
        if fit is None:
            raise InputError("RunSet.table", str(self.path), f"a set with a {layout.FIT} "
                             "(call RunSet.compute_fit() or run taplab fit on it first)")
        return rows_frame(fit.get("members") or [])

    def analyze(self, **options_: Any) -> dict[str, Any]:
        """``taplab analyze`` on every run of the set (fields of ``AnalyzeOptions``).

        Returns
        -------
        dict
            Each run's result of :func:`~taplab.analysis.pipeline.analyze.analyze_run` by
            directory.
        """
        opts = options(AnalyzeOptions, options_, "RunSet.analyze (AnalyzeOptions)")
        if self.kind == REPLICAS:
            return analyze_replica_set(self.path, opts)
        if sweeps.replica_sets(self.path):
            return analyze_replica_sweep(self.path, opts)
        return analyze_sweep(self.path, opts)

    def compute_fit(self, **options_: Any) -> dict[str, Any]:
        """``taplab fit`` on the set (fields of ``FitOptions``): every member, then the set's
        ``fit.json``, which is returned (and is :attr:`fit` from then on)."""
        opts = options(FitOptions, options_, "RunSet.compute_fit (FitOptions)")
        if self.kind == REPLICAS:
            return fit_replica_set(self.path, opts)
        return fit_sweep(self.path, opts)
