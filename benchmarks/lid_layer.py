"""Where the overburden sits, and who moves in the gentle taps (docs/results.md, 2026-12-17).

    .venv/bin/python benchmarks/lid_layer.py RUN [RUN ...] [--markdown]

The overburden acts on the beads of the top layer (the centres within
``lid_layer_diameters`` of the topmost one). Which beads those are is read back from the kept
states by the decks' own rule: the layer of the prepared pile when the run kept it
(``lid_reselect = false``, every run before 2026-12-17), the layer of the pile before its
last strong tap when each strong tap re-selected it. For each run directory (one pack, with
kept states before every strong tap and around the gentle taps) it prints, at the start of the
gentle stage: how many beads carry the load, how deep below the topmost centre the median and
the deepest of them lie (in mean diameters), how many unloaded beads lie above the median
loaded one, and over the gentle stage (first to last kept state): how many of those unloaded
beads and how many of the others moved by more than a tenth of a diameter, and the packing
change. Nothing is run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from taplab.workflow.rundata import RunData

STRONG = ("compact", "reset")
MOVED_DIAMETERS = 0.1


def _positions(data: RunData, tap: int) -> tuple[np.ndarray, np.ndarray]:
    """Ids (sorted) and positions of the kept state after ``tap``."""
    state = data.state(tap)
    ids = np.asarray(state._node["particles/id"])
    order = np.argsort(ids)
    return ids[order], np.asarray(state._node["particles/position"])[order]


def pack_row(run: Path) -> dict:
    """The numbers of one pack."""
    with RunData(run) as data:
        cell = data.params["inputs"]["scene"]["cell"]
        beads = data.params["scene"]["beads"]
        reselect = bool(cell.get("lid_reselect", False))  # absent: a run before the key
        layer_d = float(cell.get("lid_layer_diameters", 1.5))
        taps = data.taps
        index = np.asarray(taps["index"]).astype(int)
        stage = np.asarray(taps["stage"]).astype(str)
        kept = set(data.kept_taps())
        gentle = [int(t) for t in index[stage == "gentle"] if int(t) in kept]
        first_gentle = int(index[stage == "gentle"].min())
        strong = index[np.isin(stage, STRONG) & (index < first_gentle)]
        chosen = int(strong.max()) - 1 if reselect and strong.size else 0
        ids0, p0 = _positions(data, chosen)
        d = float(beads["diameter_m"])
        z0 = p0[:, 2]
        loaded = ids0[z0 >= z0.max() - layer_d * d]
        ids, start = _positions(data, first_gentle - 1)
        _, end = _positions(data, gentle[-1])
        phi = np.asarray(taps["phi_com"], dtype=float)
    is_loaded = np.isin(ids, loaded)
    z = start[:, 2]
    depth = (z.max() - z[is_loaded]) / d
    free_above = ~is_loaded & (z > np.median(z[is_loaded]))
    moved = np.linalg.norm(end - start, axis=1) > MOVED_DIAMETERS * d
    dphi = phi[index == gentle[-1]][0] - phi[index == first_gentle - 1][0]
    return {"run": str(run), "reselect": reselect, "n": int(ids.size),
            "loaded": int(is_loaded.sum()), "depth_median": float(np.median(depth)),
            "depth_max": float(depth.max()), "free_above": int(free_above.sum()),
            "moved_free_above": int((moved & free_above).sum()),
            "moved_other": int((moved & ~free_above).sum()),
            "gentle_taps": gentle[-1] - first_gentle + 1, "dphi_com": float(dphi)}


def main(argv: list[str]) -> int:
    markdown = "--markdown" in argv
    runs = [Path(a) for a in argv if a != "--markdown"]
    if not runs:
        print(__doc__)
        return 2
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
