"""Where the overburden sits, and who moves in the gentle taps (docs/results.md, 2026-12-17).

    .venv/bin/python benchmarks/lid_layer.py RUN [RUN ...] [--markdown]
    .venv/bin/python benchmarks/lid_layer.py RUN [RUN ...] --strong-taps

The overburden acts on the beads of the top layer (the centres within ``lid_layer_diameters``
of the topmost one). Which beads those are, the kept states say (``particles/loaded``); states
recorded before that column are read by the decks' own rule: the layer of the prepared pile
when the run kept it (``lid_reselect = false``, every run before 2026-12-17), the layer of the
pile before its last strong tap when each strong tap re-selected it. For each run directory
(one pack, with kept states before every strong tap and around the gentle taps) it prints, at
the start of the gentle stage: how many beads carry the load, how deep below the topmost centre
the median and the deepest of them lie (in mean diameters), how many unloaded beads lie above
the median loaded one, and over the gentle stage (first to last kept state): how many of those
unloaded beads and how many of the others moved by more than a tenth of a diameter, and the
packing change. With ``--strong-taps`` (a run whose strong taps re-select the layer, all their
states kept) it tells instead how far the layer each strong tap loaded had sunk by that tap's
end: what re-selection leaves of the sinking. Nothing is run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from taplab.analysis.lid_layer import by_rule, measure
from taplab.analysis.pipeline.readers import (
    LID_LAYER_DIAMETERS,
    loaded_beads,
    loaded_layer,
    sorted_state,
)
from taplab.workflow import overburden
from taplab.workflow.rundata import RunData

MOVED_DIAMETERS = 0.1


def pack_row(run: Path) -> dict:
    """The numbers of one pack (``loaded_layer``'s, and who moved over the gentle taps)."""
    with RunData(run) as data:
        layer, why = loaded_layer(data, "gentle")
        if layer is None:
            raise SystemExit(f"{run}: {why}")
        taps = data.taps
        index = np.asarray(taps["index"]).astype(int)
        stage = np.asarray(taps["stage"]).astype(str)
        kept = set(data.kept_taps())
        first = int(index[stage == "gentle"].min())
        last = max(int(t) for t in index[stage == "gentle"] if int(t) in kept)
        ids, start = sorted_state(data, first - 1)
        _, end = sorted_state(data, last)
        phi = np.asarray(taps["phi_com"], dtype=float)
        d = float(data.params["scene"]["beads"]["diameter_m"])
        period = data.window_size()[0] if data.periodic()[0] else None
    free_above = np.isin(ids, layer.above_ids)
    step = end - start
    if period:  # minimum image: a bead crossing the periodic boundary has not moved a period
        step[:, 0] -= period * np.round(step[:, 0] / period)
    moved = np.linalg.norm(step, axis=1) > MOVED_DIAMETERS * d
    return {"run": str(run), "reselect": layer.reselected, "n": int(ids.size),
            "loaded": layer.n_loaded, "depth_median": layer.depth_median_d,
            "depth_max": layer.depth_max_d, "free_above": layer.unloaded_above,
            "moved_free_above": int((moved & free_above).sum()),
            "moved_other": int((moved & ~free_above).sum()), "gentle_taps": last - first + 1,
            "dphi_com": float(phi[index == last][0] - phi[index == first - 1][0])}


def strong_taps(run: Path) -> str:
    """Within each strong tap of a re-selecting run: how far the layer it loaded sank."""
    with RunData(run) as data:
        d = float(data.params["scene"]["beads"]["diameter_m"])
        cell = data.params["inputs"]["scene"]["cell"]
        layer_m = float(cell.get("lid_layer_diameters", LID_LAYER_DIAMETERS)) * d
        index = np.asarray(data.taps["index"]).astype(int)
        stage = np.asarray(data.taps["stage"]).astype(str)
        kept = set(data.kept_taps())
        rows = []
        for tap in index[np.isin(stage, overburden.RESELECTING_KINDS)]:
            if tap - 1 not in kept or tap not in kept:
                continue
            ids0, p0 = sorted_state(data, int(tap) - 1)
            ids1, p1 = sorted_state(data, int(tap))
            # the group the tap loaded: dumped with its end state, or by the decks' rule
            loaded = loaded_beads(data, int(tap))
            source = "dumped" if loaded is not None else "rule"
            if loaded is None:
                loaded = by_rule(ids0, p0[:, 2], layer_m, ids1)
            layer = measure(ids1, p1[:, 2], loaded, d, True, int(tap) - 1, source)
            if layer is None:
                continue
            left = loaded & ~overburden.top_layer(p1[:, 2], layer_m)
            rows.append((layer.n_loaded, int(left.sum()), layer.depth_max_d, layer.unloaded_above))
    if not rows:
        return f"{run}: no strong tap with its states before and after kept"
    a = np.array(rows, dtype=float)
    return (f"{run}: over {len(a)} strong taps, of ~{a[:, 0].mean():.0f} beads loaded before a "
            f"tap {a[:, 1].mean():.1f} (at most {a[:, 1].max():.0f}) had left the layer after "
            f"it; the deepest lay {a[:, 2].max():.2f} d below the top; unloaded beads above the "
            f"median loaded one: at most {a[:, 3].max():.0f}")


def main(argv: list[str]) -> int:
    markdown = "--markdown" in argv
    runs = [Path(a) for a in argv if a not in ("--markdown", "--strong-taps")]
    if not runs:
        print(__doc__)
        return 2
    if "--strong-taps" in argv:
        for run in runs:
            print(strong_taps(run))
        return 0
    if markdown:
        print("| run | layer | beads | loaded | depth of the loaded: median, deepest [d] | "
              "unloaded above | moved: of those, others | gentle taps | Δφ_com |")
        print("|---|---|---|---|---|---|---|---|---|")
    for run in runs:
        r = pack_row(run)
        layer = "re-selected" if r["reselect"] else "prepared"
        if markdown:
            print(f"| {r['run']} | {layer} | {r['n']} | {r['loaded']} | {r['depth_median']:.2f}, "
                  f"{r['depth_max']:.2f} | {r['free_above']} | {r['moved_free_above']}, "
                  f"{r['moved_other']} | {r['gentle_taps']} | {r['dphi_com']:+.1e} |")
        else:
            print(f"{r['run']}: layer {layer}, {r['loaded']} of {r['n']} beads loaded, median "
                  f"{r['depth_median']:.2f} d and deepest {r['depth_max']:.2f} d below the top; "
                  f"{r['free_above']} unloaded beads above the median loaded one; over "
                  f"{r['gentle_taps']} gentle taps {r['moved_free_above']} of them and "
                  f"{r['moved_other']} others moved > {MOVED_DIAMETERS} d, "
                  f"dphi_com {r['dphi_com']:+.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
