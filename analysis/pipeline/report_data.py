"""What a report page shows of one run directory, read through RunData.

:func:`collect` reads ``params.json``, ``summary.json``, ``fit.json``, the attributes of
``run.h5`` and every figure under ``RUN/figures``; a file that cannot be read becomes a note
on the page, not an error. When the run has no ``fit.json``, :func:`no_fit_reason` says why as
far as the kept states tell (the reason shown for every number the fit would give).
"""

from __future__ import annotations

import contextlib
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from taplab.analysis import aging
from taplab.analysis.pipeline.report_figures import Figure, find_figures
from taplab.analysis.pipeline.report_numbers import Sources
from taplab.workflow.errors import TaplabError
from taplab.workflow.layout import H5
from taplab.workflow.rundata import RunData


@dataclass
class ReportData:
    """What the page of one run shows, collected from its directory."""

    root: Path
    params: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    fit: dict[str, Any] = field(default_factory=dict)
    no_fit: str = ""
    probing: str | None = None
    run_attrs: dict[str, Any] = field(default_factory=dict)
    figures: list[Figure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def sources(self) -> Sources:
        """What the headline table is read from."""
        return Sources(self.params, self.summary, self.fit, self.no_fit, self.probing)


def _plain(value: Any) -> Any:
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return value


def _run_attrs(run: RunData) -> dict[str, Any]:
    if not run.has_h5:
        return {}
    try:
        out = {k: _plain(v) for k, v in run.attrs().items()}
        taps = run.kept_taps()
        out["kept states"] = len(taps)
        if taps:
            out["kept taps"] = f"{taps[0]} … {taps[-1]}"
        return out
    except TaplabError as exc:
        return {H5: f"unreadable ({exc})"}


def probing_states(run: RunData, stage: str) -> int:
    """How many kept rest states the fit of ``stage`` would use.

    Those kept after its taps and the one kept just before its first tap (t_w = 0); without
    a tap table, the states whose ``stage`` attribute is ``stage``.
    """
    taps = run.taps
    kept = run.kept_taps()
    if "stage" not in taps or "index" not in taps:
        return sum(1 for s in run.iter_states() if s.stage == stage)
    idx = {int(i) for i, s in zip(taps["index"], taps["stage"], strict=True) if s == stage}
    if not idx:
        return 0
    return sum(1 for t in kept if t in idx) + (min(idx) - 1 in kept)


def no_fit_reason(run: RunData) -> str:
    """Why a run has no fit.json, as far as its kept states tell."""
    base = f"no fit.json (run taplab fit {run.root})"
    try:
        if not run.has_h5:
            return base
        stage = run.probing_stage()
        if stage is None:
            return f"{base}: the run has no probing stage (taps of amplitude > 0 with kept states)"
        n = probing_states(run, stage)
    except TaplabError:
        return base
    if n < aging.MIN_STATES:
        return (f"no fit.json: the probing stage {stage!r} has {n} kept rest states, and the "
                f"fit needs >= {aging.MIN_STATES}")
    return base


def collect(root: str | os.PathLike[str], run: RunData | None = None,
            figures: bool = True) -> ReportData:
    """Read params.json, summary.json, fit.json, the attributes of run.h5 and every figure.

    ``run`` is the run already open, if any: its notes (a rebuilt run.h5) are shown too.
    Without ``figures``, the figures are not read.
    """
    with contextlib.nullcontext(run) if run is not None else RunData(root) as run:
        layout = run.layout
        data = ReportData(layout.root)
        for attr, path, read in (("params", layout.params, run.params_json),
                                 ("summary", layout.summary, lambda: run.summary),
                                 ("fit", layout.fit, run.fit_json)):
            try:
                value = read()
            except TaplabError as exc:
                data.notes.append(f"{path.name} could not be read: {exc}")
                continue
            if path.is_file():
                setattr(data, attr, value)
            elif attr != "fit":
                data.notes.append(f"{path.name} is missing")
        if not data.fit:
            data.no_fit = no_fit_reason(run)
        with contextlib.suppress(TaplabError):
            data.probing = run.probing_stage() if run.has_h5 else None
        data.run_attrs = _run_attrs(run)
        data.notes.extend(run.notes)
    if figures:
        data.figures = find_figures(layout.figures)
    return data
