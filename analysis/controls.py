"""The controls a pack must pass before its yield fraction and exponents count.

Four. ``overburden`` is read from the kept states, the others from summary.json's per-tap
records (``taplab analyze`` writes their ``sliding_fraction``; ``quiet`` and ``phi_com`` come
with the run):

``null``
    The last null tap before the probe (the cell at rest for a tap's duration) yields far
    less than the probe: ``F_null <= MAX_NULL_RATIO * F_probe`` (the probe's mean). Above it
    the probe's F holds more than a tenth of motion the drive did not cause.
``gentle``
    The probe does not compact the pack: ``|delta phi_com| <= MAX_GENTLE_DPHI`` over the
    probing stage, the paper's "no measurable compaction" read as the 1e-3 the strong taps
    exceed (they compact by 3-7e-3 in three taps on the reference window, docs/results.md).
``at_rest``
    The pile was at rest between the probing taps and when the probe began: the relaxation
    cap ends a tap with the pile still moving (summary.json's ``quiet``). A pack whose taps
    keep reaching the cap is creeping or rearranging between taps: its speckle decorrelation
    and yield fraction then measure that motion as much as the taps'. Over the six packs of
    ``fig3-window --replicas 2`` (docs/results.md) the packs that passed the other two controls
    had 0-2 % of their gentle taps ended by the cap, those that failed them 9-17 %:
    :data:`MAX_NOT_QUIET` lies between.

``overburden``
    The overburden rests on the pile when the probe starts: of the beads that carry it
    (:mod:`taplab.analysis.lid_layer`), at most ``MAX_UNLOADED_ABOVE`` as many unloaded beads
    lie above the median loaded one. Loaded beads chosen once sink under strong taps and
    leave an unloaded free surface above them, which the gentle taps then rearrange: after 120
    strong taps on the reference window 0.79 and 0.81, after 20 taps 0.05 and 0, on
    ``default`` 0 (docs/results.md, 2026-12-17). A run without an overburden has nothing to
    check here, and passes it.

A control with nothing to read (an old run, a run not analysed) is ``None``, never a pass.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from taplab.analysis.lid_layer import NO_OVERBURDEN, LoadedLayer

#: Largest fraction of the probing taps the cap may end for the pack to count as at rest.
MAX_NOT_QUIET = 0.05
#: Largest null-tap yield fraction, as a fraction of the probe's mean one.
MAX_NULL_RATIO = 0.1
#: Largest |change of phi_com| over the probing stage of a gentle probe.
MAX_GENTLE_DPHI = 1e-3
#: Largest number of unloaded beads above the median loaded one, per loaded bead.
MAX_UNLOADED_ABOVE = 0.1


def _around(taps: list[dict[str, Any]], probe_stage: str | None
            ) -> tuple[list[dict[str, Any]], list[dict[str, Any]], list[dict[str, Any]]]:
    """(the probing taps, every tap before the first, the null taps before it)."""
    probe = [t for t in taps if t.get("stage") == probe_stage]
    if not probe:
        return [], [], []
    before = [t for t in taps if t["index"] < probe[0]["index"]]
    return probe, before, [t for t in before if t.get("stage") == "null"]


def rest_block(taps: list[dict[str, Any]], probe_stage: str | None,
               stages: list[dict[str, Any]] | None = None
               ) -> tuple[dict[str, Any], list[str]]:
    """The ``at_rest`` block of fit.json and the messages it calls for.

    Parameters
    ----------
    taps
        summary.json's per-tap records (with ``stage`` and ``quiet``).
    probe_stage
        The probing stage's kind (``gentle``).
    stages
        summary.json's stage entries, for the re-settles after a modulus ramp (reported in
        ``resettles_not_quiet``; the null taps after them are the control).

    Returns
    -------
    block, messages
        ``probe_taps``, ``probe_taps_not_quiet``, ``control_quiet`` (the last null tap before
        the probe), ``resettles_not_quiet`` (indices of the stages up to the probe whose
        re-settle ended at its cap), ``at_rest`` (``None`` when the records predate ``quiet``).
    """
    probe, _, nulls = _around(taps, probe_stage)
    if not probe:
        return {"at_rest": None, "message": f"no {probe_stage} taps in summary.json"}, []
    if any(t.get("quiet") is None for t in probe):
        return {"at_rest": None, "message": "summary.json has no per-tap 'quiet' (a run "
                "recorded before taplab reported it)"}, []
    control = nulls[-1].get("quiet") if nulls else None
    n_not = sum(t["quiet"] is False for t in probe)
    at_rest = n_not <= MAX_NOT_QUIET * len(probe) and control is not False
    block = {"probe_taps": len(probe), "probe_taps_not_quiet": n_not,
             "null_taps_before": len(nulls),
             # every null tap before the probe, the rests' included (they may end at the cap
             # while the pack creeps: that is what they wait out), and the control's own
             "null_taps_not_quiet": sum(t.get("quiet") is False for t in nulls),
             "control_taps_not_quiet": sum(t.get("quiet") is False for t in nulls
                                           if t.get("stage_index") == nulls[-1].get(
                                               "stage_index")) if nulls else 0,
             "control_quiet": control,
             "resettles_not_quiet": [e["index"] for e in stages or []
                                     if (e.get("resettle") or {}).get("quiet") is False
                                     and e["index"] <= probe[0].get("stage_index", -1)],
             "max_not_quiet_fraction": MAX_NOT_QUIET,
             "at_rest": at_rest}
    messages = []
    if n_not > MAX_NOT_QUIET * len(probe):
        messages.append(f"the pack was not at rest while probed: the relaxation cap ended "
                        f"{n_not} of its {len(probe)} {probe_stage} taps with the pile still "
                        f"moving (more than {MAX_NOT_QUIET:.0%}); alpha, beta and F measure "
                        "that motion too")
    if control is False:
        messages.append("the null-tap control before the probe ended with the pile still "
                        "moving: the pack was creeping when the probe started")
    return block, messages


def _value(t: dict[str, Any], key: str) -> float | None:
    v = t.get(key)
    return None if v is None or isinstance(v, bool) else float(v)


def null_block(taps: list[dict[str, Any]], probe_stage: str | None
               ) -> tuple[dict[str, Any], list[str]]:
    """The null-tap control: the last null tap's F against the probe's mean F.

    Returns
    -------
    block, messages
        ``F_null``, ``F_probe`` (mean over the probing taps with a value), ``ratio``,
        ``max_ratio`` and ``passed`` (``None`` without a null tap or without yield fractions).
    """
    probe, _, nulls = _around(taps, probe_stage)
    F = [x for t in probe if (x := _value(t, "sliding_fraction")) is not None]
    F_null = _value(nulls[-1], "sliding_fraction") if nulls else None
    block: dict[str, Any] = {"F_null": F_null, "F_probe": float(np.mean(F)) if F else None,
                             "max_ratio": MAX_NULL_RATIO, "ratio": None, "passed": None}
    if not nulls:
        block["message"] = f"no null tap before the {probe_stage} taps"
        return block, []
    if F_null is None or not F:
        block["message"] = "no yield fraction in summary.json (run taplab analyze first)"
        return block, []
    if block["F_probe"] <= 0:
        block["message"] = "the probe slid no contact: nothing to compare the null tap with"
        return block, []
    ratio = F_null / block["F_probe"]
    block["ratio"] = ratio
    block["passed"] = bool(F_null <= MAX_NULL_RATIO * block["F_probe"])
    msgs = [] if block["passed"] else [
        f"the null-tap control failed: F_null = {F_null:.3g} is {ratio:.2g} of the probe's "
        f"mean F = {block['F_probe']:.3g} (at most {MAX_NULL_RATIO:g}): the pack moves "
        "without the drive"]
    return block, msgs


def gentle_block(taps: list[dict[str, Any]], probe_stage: str | None
                 ) -> tuple[dict[str, Any], list[str]]:
    """The gentleness control: the change of phi_com over the probing stage.

    The change runs from the state before the first probing tap (the previous tap's phi_com)
    to the state after the last one.

    Returns
    -------
    block, messages
        ``dphi_com``, ``max_abs_dphi`` and ``passed`` (``None`` without phi_com).
    """
    probe, before, _ = _around(taps, probe_stage)
    block: dict[str, Any] = {"dphi_com": None, "max_abs_dphi": MAX_GENTLE_DPHI, "passed": None}
    start = _value(before[-1], "phi_com") if before else None
    end = _value(probe[-1], "phi_com") if probe else None
    if start is None or end is None:
        block["message"] = "no phi_com before and after the probing taps"
        return block, []
    d = end - start
    block["dphi_com"] = d
    block["passed"] = bool(abs(d) <= MAX_GENTLE_DPHI)
    msgs = [] if block["passed"] else [
        f"the probe was not gentle: phi_com changed by {d:+.2g} over the {probe_stage} taps "
        f"(at most {MAX_GENTLE_DPHI:g} in size): the pack compacts or dilates as it is probed"]
    return block, msgs


def overburden_block(layer: LoadedLayer | None, why: str = ""
                     ) -> tuple[dict[str, Any], list[str]]:
    """The overburden control: the loaded layer still on top when the probe starts.

    Parameters
    ----------
    layer, why
        :func:`taplab.analysis.pipeline.readers.loaded_layer`'s answer: the layer, or ``None`` and
        why it could not be read. ``why`` equal to
        :data:`~taplab.analysis.lid_layer.NO_OVERBURDEN` (no overburden) is a pass.

    Returns
    -------
    block, messages
        The layer's numbers (``n_loaded``, depths, ``unloaded_above`` and its fraction),
        ``max_fraction`` and ``passed`` (``None`` when the layer could not be read).
    """
    block: dict[str, Any] = {"max_fraction": MAX_UNLOADED_ABOVE, "passed": None}
    if layer is None:
        block["message"] = why or "the loaded layer was not read"
        block["passed"] = True if why == NO_OVERBURDEN else None
        return block, []
    block.update(layer.as_dict())
    block["passed"] = bool(layer.unloaded_above_fraction <= MAX_UNLOADED_ABOVE)
    how = ("re-selected before each strong tap" if layer.reselected else
           "chosen at preparation; lid_reselect = true keeps the load on top")
    msgs = [] if block["passed"] else [
        f"the overburden sank into the pile: {layer.unloaded_above} unloaded beads lie above "
        f"the median of the {layer.n_loaded} loaded ones (at most {MAX_UNLOADED_ABOVE:g} per "
        f"loaded bead), a free surface the gentle taps rearrange (the layer {how})"]
    return block, msgs


def pack_controls(taps: list[dict[str, Any]], probe_stage: str | None,
                  stages: list[dict[str, Any]] | None = None,
                  layer: tuple[LoadedLayer | None, str] | None = None
                  ) -> tuple[dict[str, Any], dict[str, Any], list[str]]:
    """Every control of one pack: fit.json's ``at_rest`` and ``controls`` blocks, and messages.

    Parameters
    ----------
    layer
        :func:`taplab.analysis.pipeline.readers.loaded_layer`'s answer, for the overburden control;
        ``None``: not read (the control is then ``None``).

    Returns
    -------
    at_rest, controls, messages
        :func:`rest_block`; ``{"null": ..., "gentle": ..., "overburden": ...,
        "at_rest": bool | None, "passed": bool | None}`` where ``passed`` is ``False`` once
        any control fails, ``None`` while one cannot be read and none failed.
    """
    rest, m_rest = rest_block(taps, probe_stage, stages)
    null, m_null = null_block(taps, probe_stage)
    gentle, m_gentle = gentle_block(taps, probe_stage)
    load, m_load = overburden_block(*(layer or (None, "")))
    verdicts = [null["passed"], gentle["passed"], load["passed"], rest["at_rest"]]
    passed = False if False in verdicts else (None if None in verdicts else True)
    controls = {"null": null, "gentle": gentle, "overburden": load, "at_rest": rest["at_rest"],
                "passed": passed}
    return rest, controls, m_null + m_gentle + m_load + m_rest
