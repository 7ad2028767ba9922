"""Whether a pack was at rest while it was probed: the taps the relaxation cap ended.

A tap ends at the first relaxation check where the pile is quiet, or at the cap
``relaxation.max_s`` with the pile still moving (summary.json's per-tap ``quiet``). A pack
whose taps keep reaching the cap is creeping or rearranging between taps: its speckle
decorrelation and yield fraction then measure that motion as much as the taps'. Over the six
packs of ``fig3-window --replicas 2`` (docs/results.md) the packs that also passed the null-tap and
compaction controls had 0-2 % of their gentle taps ended by the cap, those that failed them
9-17 %: :data:`MAX_NOT_QUIET` lies between.
"""

from __future__ import annotations

from typing import Any

#: Largest fraction of the probing taps the cap may end for the pack to count as at rest.
MAX_NOT_QUIET = 0.05


def rest_block(taps: list[dict[str, Any]], probe_stage: str | None
               ) -> tuple[dict[str, Any], list[str]]:
    """The ``at_rest`` block of fit.json and the messages it calls for.

    Parameters
    ----------
    taps
        summary.json's per-tap records (with ``stage`` and ``quiet``).
    probe_stage
        The probing stage's kind (``gentle``).

    Returns
    -------
    block, messages
        ``probe_taps``, ``probe_taps_not_quiet``, ``control_quiet`` (the last null tap before
        the probe), ``at_rest`` (``None`` when the records predate ``quiet``).
    """
    probe = [t for t in taps if t.get("stage") == probe_stage]
    if not probe:
        return {"at_rest": None, "message": f"no {probe_stage} taps in summary.json"}, []
    if any(t.get("quiet") is None for t in probe):
        return {"at_rest": None, "message": "summary.json has no per-tap 'quiet' (a run "
                "recorded before taplab reported it)"}, []
    first = probe[0]["index"]
    nulls = [t for t in taps if t.get("stage") == "null" and t["index"] < first]
    control = nulls[-1].get("quiet") if nulls else None
    n_not = sum(t["quiet"] is False for t in probe)
    at_rest = n_not <= MAX_NOT_QUIET * len(probe) and control is not False
    block = {"probe_taps": len(probe), "probe_taps_not_quiet": n_not,
             "null_taps_before": len(nulls),
             "null_taps_not_quiet": sum(t.get("quiet") is False for t in nulls),
             "control_quiet": control, "max_not_quiet_fraction": MAX_NOT_QUIET,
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
