"""phi_bulk in a box held fixed against the one that follows the surface (docs/results.md).

    .venv/bin/python benchmarks/check_bulk_box.py /work/runs/fig3-window/taps=120

``phi_bulk`` measures a box kept 2 diameters below the top envelope, so on a pile a few beads
tall its box moves as the surface does and a change of phi_bulk mixes the pack's change with
the box's. This script reads the kept states of a run's gentle stage (and the rest state before
it) and prints, per state: the surface height, ``phi_bulk`` (the moving box), the fraction in
one box held fixed (that of the first state, its top lowered to the lowest box top over the
stage, so it is inside the pile in every state; same sample points: a change comes from beads
that moved), and ``phi_com``. The last line gives the changes from the first to the last state.
Nothing is run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from taplab.workflow.packing import bulk_box, phi_bulk, phi_in_box, surface_height
from taplab.workflow.rundata import RunData


def states_of_stage(run: RunData, stage: str) -> list[int]:
    """The kept states of ``stage``: the one before its first tap, then each after a tap."""
    taps = run.taps
    idx = np.asarray(taps["index"], int)
    mine = sorted(int(i) for i, s in zip(idx, taps["stage"], strict=True) if str(s) == stage)
    kept = set(run.kept_taps())
    return [t for t in [mine[0] - 1, *mine] if t in kept] if mine else []


def rows(root: Path, stage: str) -> list[dict]:
    """One dict per kept state of ``stage`` (see the module docstring)."""
    with RunData(root) as run:
        window = run.window()
        if window is None:
            raise SystemExit(f"{root}: the run has no window geometry")
        taps = run.taps
        phi_com = dict(zip(np.asarray(taps["index"], int), np.asarray(taps["phi_com"], float),
                           strict=True))
        states = []
        for t in states_of_stage(run, stage):
            p = run.state(t).columns("particles")
            states.append((t, np.asarray(p["position"], float), np.asarray(p["radius"], float)))
    if not states:
        raise SystemExit(f"{root}: no kept state in stage {stage!r}")
    boxes = [bulk_box(p, r, window) for _, p, r in states]
    if any(b is None for b in boxes):
        raise SystemExit(f"{root}: the pile is too small for a bulk box")
    fixed = boxes[0].copy()
    fixed[2, 1] = min(b[2, 1] for b in boxes)
    out = []
    for (t, p, r), box in zip(states, boxes, strict=True):
        out.append({"tap": t, "surface_m": surface_height(p, r, window),
                    "box_top_m": float(box[2, 1]), "phi_bulk": phi_bulk(p, r, window),
                    "phi_fixed_box": phi_in_box(p, r, window, fixed),
                    "phi_com": float(phi_com.get(t, np.nan))})
    d = 2.0 * float(states[0][2].mean())
    vol = float(np.prod(np.diff(fixed, axis=1)))
    bead = 4.0 / 3.0 * np.pi * float(np.mean(states[0][2] ** 3))
    out.append({"mean_diameter_m": d, "fixed_box_m": fixed.tolist(), "fixed_box_diameters":
                (np.diff(fixed, axis=1).ravel() / d).tolist(),
                "fixed_box_bead_volumes": vol / bead})
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", type=Path, help="an analysed run directory")
    ap.add_argument("--stage", default="gentle", help="the stage whose states are read")
    ap.add_argument("--json", type=Path, help="also write the rows here")
    a = ap.parse_args(argv)
    out = rows(a.run, a.stage)
    d = out[-1]["mean_diameter_m"]
    print(f"{'tap':>5} {'h/d':>7} {'box top/d':>9} {'phi_bulk':>9} {'fixed box':>9} "
          f"{'phi_com':>9}")
    for r in out[:-1]:
        print(f"{r['tap']:5d} {r['surface_m'] / d:7.3f} {r['box_top_m'] / d:9.3f} "
              f"{r['phi_bulk']:9.5f} {r['phi_fixed_box']:9.5f} {r['phi_com']:9.5f}")
    first, last, info = out[0], out[-2], out[-1]
    print(f"fixed box {' x '.join(f'{x:.2f}' for x in info['fixed_box_diameters'])} diameters "
          f"({info['fixed_box_bead_volumes']:.0f} bead volumes)")
    print("change first -> last: " + ", ".join(
        f"{k} {last[k] - first[k]:+.2e}" for k in ("phi_bulk", "phi_fixed_box", "phi_com")))
    if a.json:
        a.json.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
