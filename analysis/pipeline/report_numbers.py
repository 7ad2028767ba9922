"""The rows of a report's headline table, and what they are read from.

:class:`Sources` holds what a run directory says (``params.json``, ``summary.json``,
``fit.json``) as plain mappings; :class:`Row` is one quantity with this run's value (or "not
measured" and why) beside the paper's and the trap model's. The helpers read the per-tap table
and aggregated ``fit.json`` files (``K_mean`` / ``K_sem`` keys: mean ± sem over several runs);
:func:`headline_html` writes the table. What the rows say is
:mod:`taplab.analysis.pipeline.report_headline`'s.
"""

from __future__ import annotations

import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from taplab.analysis.pipeline.numtext import is_number, num
from taplab.analysis.pipeline.packs import TW_COMPARE

NOT_MEASURED = "not measured"

@dataclass(frozen=True)
class Row:
    """One line of the headline table.

    ``run`` is this run's value ("not measured" when ``measured`` is False, then ``why``
    says why); ``why`` is otherwise a remark under the value. ``passed`` is a control's
    verdict (None for a plain number).
    """

    quantity: str
    run: str
    paper: str = ""
    model: str = ""
    why: str = ""
    measured: bool = True
    passed: bool | None = None


@dataclass
class RowGroup:
    """Rows under one heading of the table."""

    title: str
    rows: list[Row] = field(default_factory=list)


@dataclass
class Sources:
    """What the headline is read from, as plain mappings.

    Attributes
    ----------
    params, summary, fit
        ``params.json``, ``summary.json`` and ``fit.json`` (``{}`` when absent).
    no_fit
        Why there is no ``fit.json`` (shown as the reason of every number the fit gives).
    probing
        The probing stage when known from ``run.h5``
        (:meth:`taplab.workflow.rundata.RunData.probing_stage`).
    """

    params: Mapping[str, Any] = field(default_factory=dict)
    summary: Mapping[str, Any] = field(default_factory=dict)
    fit: Mapping[str, Any] = field(default_factory=dict)
    no_fit: str = ""
    probing: str | None = None


def missing(quantity: str, why: str, paper: str = "", model: str = "") -> Row:
    """A row whose value is not measured, saying why."""
    return Row(quantity, NOT_MEASURED, paper, model, why or "no reason recorded", False)


def get(obj: Any, *path: str) -> Any:
    """``obj[path[0]][path[1]]...``, ``None`` where a level is missing or not a mapping."""
    for key in path:
        if not isinstance(obj, Mapping):
            return None
        obj = obj.get(key)
    return obj


def series(values: Sequence[float]) -> str:
    """``first → last, mean m (n taps)``."""
    if len(values) == 1:
        return f"{num(values[0])} (1 tap)"
    return (f"{num(values[0])} → {num(values[-1])}, mean {num(float(np.mean(values)))} "
            f"({len(values)} taps)")


# ------------------------------------------------------------------------------ aggregates


def replica_count(fit: Mapping[str, Any]) -> int | None:
    """How many runs an aggregated ``fit.json`` averages (its ``replicas``), if it says."""
    n = fit.get("replicas", fit.get("n_replicas"))
    if isinstance(n, int) and not isinstance(n, bool):
        return n
    return len(n) if isinstance(n, (list, tuple)) else None


def plus_minus(mean: Any, sem: Any) -> str:
    """``mean ± sem`` (the mean alone without a number for the sem)."""
    return num(mean) + (f" ± {num(sem, 2)}" if is_number(sem) else "")


def _of(fit: Mapping[str, Any], n: Any) -> str:
    n = n if isinstance(n, int) and not isinstance(n, bool) else replica_count(fit)
    return f"mean ± sem of {n}" if n else "mean ± sem"


def aggregated(fit: Mapping[str, Any], *names: str, key: str | None = None) -> str | None:
    """``mean ± sem (mean ± sem of n)`` of the first of ``names`` whose ``NAME_mean`` is a number.

    ``NAME_sem`` is its error and ``NAME_n`` how many runs had a value (else ``replicas``).
    With ``key``, ``NAME_mean`` and the others are mappings and ``key`` is looked up in them
    (``tau_at_tw_mean = {"10": ..., "100": ...}``).
    """
    for name in names:
        mean, sem, n = (fit.get(f"{name}_{part}") for part in ("mean", "sem", "n"))
        if key is not None:
            mean, sem, n = (v.get(key) if isinstance(v, Mapping) else None
                            for v in (mean, sem, n))
        if is_number(mean):
            return f"{plus_minus(mean, sem)} ({_of(fit, n)})"
    return None


def aggregated_series(fit: Mapping[str, Any], name: str = "F") -> str | None:
    """``first → last, mean`` of a per-tap ``NAME_mean`` list (with ``NAME_sem``), if any.

    The mean over the taps is ``NAME_avg_mean`` when ``fit`` holds it.
    """
    mean, sem = fit.get(f"{name}_mean"), fit.get(f"{name}_sem")
    if not (isinstance(mean, list) and mean and all(is_number(v) for v in mean)):
        return None
    sem = sem if isinstance(sem, list) and len(sem) == len(mean) else [None] * len(mean)
    text = f"{plus_minus(mean[0], sem[0])} → {plus_minus(mean[-1], sem[-1])}"
    avg = fit.get(f"{name}_avg_mean")
    if is_number(avg):
        text += f", mean {plus_minus(avg, fit.get(f'{name}_avg_sem'))}"
    n = fit.get(f"{name}_avg_n")
    return f"{text} ({len(mean)} taps; {_of(fit, n)})"


#: Aggregated names each headline row takes (the others are listed apart).
AGGREGATE_NAMES: dict[str, tuple[str, ...]] = {
    "F": ("F", "F_avg", "sliding_fraction"),
    "alpha": ("alpha",),
    "beta": ("beta",),
    "x": ("x", "dsigma_over_sigma0"),
    "phi_s": ("phi_s",),
    "tau": ("tau_at_tw",),
    **{f"tau{tw}": (f"tau_at_tw_{tw}", f"tau_{tw}", f"tau_tw{tw}") for tw in TW_COMPARE},
}


#: Suffix of the numbers that earlier versions of ``taplab fit`` wrote for displacements
#: multiplied by (E/E_real)^(2/3), a reading since dropped (docs/aging-analysis.md): an older
#: fit.json may still hold them; the report leaves them out.
DROPPED_SUFFIX = "_hertz"


def other_aggregates(fit: Mapping[str, Any]) -> RowGroup | None:
    """Rows for the numbers ``K_mean`` of ``fit`` that no headline row shows.

    Those of a dropped reading (:data:`DROPPED_SUFFIX`) are left out.
    """
    used = {n for names in AGGREGATE_NAMES.values() for n in names}
    rows = [Row(name, aggregated(fit, name) or "")
            for key in fit if key.endswith("_mean")
            and (name := key[: -len("_mean")]) not in used
            and not name.endswith(DROPPED_SUFFIX) and is_number(fit[key])]
    return RowGroup("Other numbers averaged over the runs", rows) if rows else None


# ------------------------------------------------------------------------------ stages


def taps_of(summary: Mapping[str, Any]) -> list[Mapping[str, Any]]:
    """The per-tap records of ``summary.json``."""
    return [t for t in summary.get("taps", []) if isinstance(t, Mapping)]


def probing_stage(src: Sources) -> str | None:
    """The probing stage: fit.json's, else run.h5's, else the weakest amplitude > 0."""
    stage = src.fit.get("stage")
    if isinstance(stage, str):
        return stage
    if src.probing is not None:
        return src.probing
    amp: dict[str, float] = {}
    for t in taps_of(src.summary):
        a = t.get("amplitude_m")
        if is_number(a) and a > 0 and isinstance(t.get("stage"), str):
            amp[t["stage"]] = min(amp.get(t["stage"], math.inf), float(a))
    return min(amp, key=lambda s: amp[s]) if amp else None


def first_block(taps: Sequence[Mapping[str, Any]], stage: str | None) -> list[Mapping[str, Any]]:
    """The first unbroken run of taps of ``stage``: the probing taps.

    A protocol may tap gently again after a reset; those taps carry the same stage name but
    are not the probing stage's (the reset row of the headline compares them).
    """
    out: list[Mapping[str, Any]] = []
    for t in taps:
        if t.get("stage") == stage:
            out.append(t)
        elif out:
            break
    return out


def strong_stage(src: Sources) -> str | None:
    """The stage of the largest tap amplitude (the compaction or the reset)."""
    amp: dict[str, float] = {}
    for t in taps_of(src.summary):
        a = t.get("amplitude_m")
        if is_number(a) and isinstance(t.get("stage"), str):
            amp[t["stage"]] = max(amp.get(t["stage"], 0.0), float(a))
    return max(amp, key=lambda s: amp[s]) if amp else None


def stage_params(src: Sources, kind: str | None) -> Mapping[str, Any]:
    """The first stage of ``params.json`` of kind ``kind`` (``{}`` if none)."""
    stages = src.params.get("stages")
    for st in stages if isinstance(stages, list) else []:
        if isinstance(st, Mapping) and st.get("kind") == kind:
            return st
    return {}


def fractions(taps: Sequence[Mapping[str, Any]], key: str = "sliding_fraction",
              slip: str | None = None) -> list[float]:
    """The yield fractions of ``taps`` (or those at slip threshold ``slip``), in order."""
    out = []
    for t in taps:
        v = t.get(key) if slip is None else get(t, "sliding_fraction_by_slip_m", slip)
        if is_number(v):
            out.append(float(v))
    return out


def slip_thresholds(taps: Sequence[Mapping[str, Any]]) -> list[str]:
    """The slip thresholds of ``sliding_fraction_by_slip_m``, ascending."""
    keys: set[str] = set()
    for t in taps:
        by = t.get("sliding_fraction_by_slip_m")
        if isinstance(by, Mapping):
            keys.update(str(k) for k in by)

    def value(k: str) -> float:
        try:
            return float(k)
        except ValueError:
            return math.inf
    return sorted(keys, key=lambda k: (value(k), k))


def si(value: Any, unit: str) -> str:
    """``value`` with an SI prefix, 3 significant digits: ``si(1e7, "Pa")`` is ``10 MPa``."""
    if not is_number(value):
        return "—"
    for factor, prefix in ((1e9, "G"), (1e6, "M"), (1e3, "k"), (1, ""), (1e-3, "m"),
                           (1e-6, "µ"), (1e-9, "n")):
        if abs(value) >= factor:
            return f"{value / factor:.3g} {prefix}{unit}"
    return f"{value:.3g} {unit}"


# ------------------------------------------------------------------------------ html


def _run_cell(row: Row) -> str:
    value = html.escape(row.run)
    if row.passed is not None:
        value = (f'<span class="{"pass" if row.passed else "fail"}">'
                 f'{"passed" if row.passed else "failed"}</span>: {value}')
    why = f'<span class="why">{html.escape(row.why)}</span>' if row.why else ""
    return f'<td class="run{"" if row.measured else " missing"}">{value}{why}</td>'


def headline_html(groups: Sequence[RowGroup], run_label: str = "this run",
                  compare: bool = True) -> str:
    """The headline table: quantity | this run | the paper (experiment) | the trap model.

    Without ``compare``, the quantity and this run's value only (a member of a sweep).
    """
    n = 4 if compare else 2
    body = []
    for g in groups:
        body.append(f'<tr class="group"><th colspan="{n}">{html.escape(g.title)}</th></tr>')
        for r in g.rows:
            other = (f"<td>{html.escape(r.paper)}</td><td>{html.escape(r.model)}</td>"
                     if compare else "")
            body.append(f"<tr><td>{html.escape(r.quantity)}</td>{_run_cell(r)}{other}</tr>")
    cols = '<col class="q"><col class="r"><col><col>' if compare else '<col class="q"><col>'
    heads = ["quantity", run_label] + (["paper (experiment)", "trap model"] if compare else [])
    head = "".join(f"<th>{html.escape(h)}</th>" for h in heads)
    cls = "headline" if compare else "headline compact"
    return (f'<table class="{cls}"><colgroup>{cols}</colgroup><thead><tr>{head}</tr>'
            f"</thead><tbody>{''.join(body)}</tbody></table>")
