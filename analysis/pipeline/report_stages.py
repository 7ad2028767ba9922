"""What each stage of a run ran at, for the report's rows that depend on the stage.

A protocol's tap stages may carry their own Young's modulus, time-step fraction and tap
length (``youngs_modulus_pa``, ``dt_fraction``, ``cycles``: :mod:`taplab.workflow.protocol`);
``params.json`` records what each ran with (``youngs_modulus_used_pa``, ``timestep_s``,
``steps_per_period``, ``dt_fraction_used``, ``cycles_used``). The preparation runs at the
scene's. ``make demo`` prepares and compacts at 10 MPa and rests, controls, probes and resets
at 100 MPa: a row that showed the scene's modulus would give the probe's wrong.

:func:`stage_runs` reads those values stage by stage, :func:`probe_index` finds the probe among
the stages and :func:`by_stage` writes a row's value: the probe's first, then every other
value with the stages that ran at it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from taplab.analysis.pipeline.numtext import is_number


@dataclass(frozen=True)
class StageRun:
    """What one stage of ``params.json`` ran at (``None`` where params.json cannot tell).

    Attributes
    ----------
    index, kind
        The stage's position in the protocol and its kind.
    youngs_modulus_pa
        The beads' Young's modulus during the stage.
    timestep_s, steps_per_period
        The DEM time step and the steps per vibration period.
    rayleigh_time_s
        The Rayleigh time of the smallest beads at the stage's modulus.
    cycles
        Vibration cycles per tap (``None`` for the preparation, which does not tap).
    """

    index: int
    kind: str
    youngs_modulus_pa: float | None
    timestep_s: float | None
    steps_per_period: int | None
    rayleigh_time_s: float | None
    cycles: int | None


def _number(value: Any) -> float | None:
    return float(value) if is_number(value) else None


def _mapping(obj: Any, key: str) -> Mapping[str, Any]:
    value = obj.get(key) if isinstance(obj, Mapping) else None
    return value if isinstance(value, Mapping) else {}


def stage_runs(params: Mapping[str, Any]) -> list[StageRun]:
    """The stages of ``params.json`` with what each ran at (``[]`` without stages).

    A stage without its own record (a ``params.json`` written before stages could have
    them) ran at the scene's values where it set none of its own; its time step is then
    unknown if it set its own modulus or ``dt_fraction``. The Rayleigh time scales as
    E^(-1/2) at fixed density, Poisson ratio and size (:meth:`taplab.workflow.scene.Beads.
    rayleigh_time_s`): the scene's, at the stage's modulus.
    """
    stages = params.get("stages")
    if not isinstance(stages, list):
        return []
    scene = _mapping(params, "scene")
    beads = _mapping(scene, "beads")
    e_scene = _number(beads.get("youngs_modulus_pa"))
    t_r = _number(beads.get("rayleigh_time_s"))
    derived = _mapping(scene, "derived")
    dt_scene = _number(scene.get("timestep_s", derived.get("timestep_s")))
    n_scene = _number(scene.get("steps_per_period", derived.get("steps_per_period")))
    cycles_scene = _number(_mapping(scene, "vibration").get("cycles"))
    out = []
    for i, st in enumerate(stages):
        st = st if isinstance(st, Mapping) else {}
        kind = str(st.get("kind", "?"))
        own_e = _number(st.get("youngs_modulus_used_pa", st.get("youngs_modulus_pa")))
        e = own_e if own_e is not None else e_scene
        as_scene = (own_e is None or own_e == e_scene) and st.get("dt_fraction") is None
        dt = _number(st.get("timestep_s")) or (dt_scene if as_scene else None)
        n = _number(st.get("steps_per_period")) or (n_scene if as_scene else None)
        rayleigh = (t_r * math.sqrt(e_scene / e) if t_r is not None and e_scene and e
                    else None)
        cycles = None
        if kind != "prepare":
            cycles = _number(st.get("cycles_used", st.get("cycles"))) or cycles_scene
        out.append(StageRun(i, kind, e, dt, int(n) if n else None, rayleigh,
                            int(cycles) if cycles else None))
    return out


def probe_index(runs: Sequence[StageRun], stage: str | None,
                probe_taps: Sequence[Mapping[str, Any]]) -> int | None:
    """The index of the probing stage: its first tap's ``stage_index``, else the first stage
    of kind ``stage`` (``None`` when neither is known)."""
    if probe_taps:
        i = probe_taps[0].get("stage_index")
        if isinstance(i, int) and not isinstance(i, bool) and 0 <= i < len(runs):
            return i
    return next((r.index for r in runs if stage is not None and r.kind == stage), None)


def stages_text(runs: Sequence[StageRun]) -> str:
    """``stage 2 (null)``, ``stages 0–2 (prepare, compact, null)``, ``stages 3, 4 and 6 (...)``.

    Three or more consecutive stages are written as a range.
    """
    kinds = ", ".join(r.kind for r in runs)
    if len(runs) == 1:
        return f"stage {runs[0].index} ({kinds})"
    spans: list[list[int]] = []
    for i in (r.index for r in runs):
        if spans and i == spans[-1][-1] + 1:
            spans[-1].append(i)
        else:
            spans.append([i])
    parts = [f"{s[0]}–{s[-1]}" if len(s) > 2 else ", ".join(map(str, s)) for s in spans]
    text = ", ".join(parts)
    if len(spans) > 1 or len(spans[0]) == 2:  # "3, 4 and 6", "1–4 and 6", "3 and 4"
        head, _, last = text.rpartition(", ")
        text = f"{head} and {last}"
    return f"stages {text} ({kinds})"


def by_stage(runs: Sequence[StageRun], probe: int | None,
             text_of: Callable[[StageRun], str | None]) -> str | None:
    """A row's value over the stages: the probe's, then each other one with its stages.

    ``text_of`` gives a stage's value as text (``None`` where the stage has none). One value
    for every stage is that value alone; else, with the probe known, ``P in the probe (and
    stages ...); B in stages ...``, and without it every value with its stages. ``None``
    when no stage has a value.
    """
    groups: dict[str, list[StageRun]] = {}
    for r in runs:
        text = text_of(r)
        if text is not None:
            groups.setdefault(text, []).append(r)
    if not groups:
        return None
    if len(groups) == 1:
        return next(iter(groups))
    mine = next((t for t, rs in groups.items() if any(r.index == probe for r in rs)), None)
    parts = []
    if mine is not None:
        same = [r for r in groups.pop(mine) if r.index != probe]
        parts.append(f"{mine} in the probe" + (f" and {stages_text(same)}" if same else ""))
    parts.extend(f"{text} in {stages_text(rs)}" for text, rs in groups.items())
    return "; ".join(parts)
