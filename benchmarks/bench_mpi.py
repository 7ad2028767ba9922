"""One against two MPI ranks on a tall column: speed-up, processors grid, and agreement.

Run:  .venv/bin/python benchmarks/bench_mpi.py [--quick] [--height 20] [--no-bad-grid]

The same protocol (a prepared pack shared by all runs, ``--compact`` strong taps, ``--gentle``
gentle taps with every rest state kept) runs on

  np=1                      one rank
  np=2 auto (* * 1)         two ranks split across the width (taplab's 'auto' grid)
  np=2 grid 1 1 *           two ranks split along the tall axis, at half the box height

The box is as tall as the insertion region (beads poured at phi ~ 0.3), about twice the
settled pile, and LIGGGHTS cuts it into equal slabs: '1 1 *' puts every bead on the lower
rank, which is why 'auto' never splits z.

LIGGGHTS on 1 and 2 ranks differs in the 5th digit, and a granular pack amplifies that, so the
runs are not expected to be identical: the observables (phi after the compaction, coordination,
the yield fraction F and the median non-affine displacement per gentle tap) must agree within
their statistical error (the spread over the gentle taps). Each difference is printed in units
of its combined standard error; |z| < 2 is agreement.

The cost per particle-step (LIGGGHTS seconds / (beads x steps)) measured here feeds the cost
projection of benchmarks/cluster/README.md. Writes benchmarks/out/mpi.json and mpi.png.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE / "out"


def _sem(x) -> float:
    import numpy as np

    x = np.asarray(x, float)
    return float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")


def main(argv: list[str] | None = None) -> int:
    import numpy as np
    from bench_dem_knobs import BASE_SCENE, observables, protocol_doc, seed_preparation, stage_time
    from taplab.workflow import protocol
    from taplab.workflow.runner import Runner, RunOptions

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="height 12 d, 3 strong + 5 gentle taps")
    ap.add_argument("--height", type=float, default=None,
                    help="fill height in bead diameters (default 20, quick 12)")
    ap.add_argument("--width", type=float, default=6.0, help="window width and thickness (d)")
    ap.add_argument("--compact", type=int, default=None, help="strong taps (default 4)")
    ap.add_argument("--gentle", type=int, default=None, help="gentle taps (default 10)")
    ap.add_argument("--no-bad-grid", action="store_true", help="skip the 1 1 * grid run")
    ap.add_argument("--retime", type=int, default=1,
                    help="rounds of re-running each run's compaction segment, interleaved "
                    "(np=1, np=2, ...), best time kept: on a shared machine the load drifts "
                    "between the main runs, and only interleaved timings compare ranks fairly")
    ap.add_argument("--work", default=None, help="keep run directories here (default: temp)")
    ap.add_argument("--out", default=str(OUT), help="where the JSON and PNG go")
    args = ap.parse_args(argv)
    height = args.height or (12.0 if args.quick else 20.0)
    compact = args.compact or (3 if args.quick else 4)
    gentle = args.gentle or (5 if args.quick else 10)
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="taplab-mpi-"))
    work.mkdir(parents=True, exist_ok=True)
    cache = work / "cache"
    os.environ["TAPLAB_CACHE"] = str(cache)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    scene = copy.deepcopy(BASE_SCENE)
    scene["cell"].update(window_x_diameters=args.width, window_y_diameters=args.width,
                         fill_height_diameters=height)
    base_doc = protocol_doc(scene, compact, gentle)
    base = protocol.from_dict(base_doc)
    runs = [("np=1", 1, "auto"), ("np=2 auto (* * 1)", 2, "auto")]
    if not args.no_bad_grid:
        runs.append(("np=2 grid 1 1 *", 2, "1 1 *"))
    res = {}
    for label, np_ranks, grid in runs:
        doc = copy.deepcopy(base_doc)
        doc["scene"]["numerics"] = {**doc["scene"]["numerics"], "processors": grid}
        proto = protocol.from_dict(doc)
        slug = label.replace(" ", "_").replace("*", "s").replace("(", "").replace(")", "")
        # One prepared pack for all (on one rank): the comparison is of the taps. Each run
        # gets a cache holding only that preparation, since the rank count is not part of a
        # stage's key and the other stages would otherwise be reused from the np=1 run.
        run_cache = cache / slug
        os.environ["TAPLAB_CACHE"] = str(run_cache)
        seed_preparation(proto, base, run_cache, work, 1)
        root = work / slug
        t0 = time.perf_counter()
        summary = Runner(proto, root, RunOptions(np=np_ranks, progress=False)).run()
        wall = time.perf_counter() - t0
        obs = observables(root)
        taps = [t for t in summary["taps"] if t["stage"] in ("compact", "gentle")]
        steps = sum(t["steps"] for t in taps)
        lig = stage_time(root)
        gentle_phi = [t["phi_bulk"] for t in summary["taps"] if t["stage"] == "gentle"]
        res[label] = {**obs, "np": np_ranks, "grid": grid, "root": root, "wall_s": wall,
                      "liggghts_s": lig,
                      "steps": steps, "phi_gentle": gentle_phi,
                      "s_per_particle_step": lig / (obs["n_particles"] * steps),
                      "particle_steps_per_s": obs["n_particles"] * steps / lig}
        print(f"  ran {label:<18} {wall:7.1f} s", file=sys.stderr, flush=True)

    retimed = retime(res, work, args.retime)
    ref = res["np=1"]
    rows = []
    for label, r in res.items():
        zF = (np.mean(r["F"]) - np.mean(ref["F"])) / math.hypot(_sem(r["F"]), _sem(ref["F"]))
        zdr = (np.median(r["dr"]) - np.median(ref["dr"])) / math.hypot(
            1.2533 * _sem(r["dr"]), 1.2533 * _sem(ref["dr"]))  # sem of a median ~1.25 x mean's
        sphi = math.hypot(_sem(r["phi_gentle"]), _sem(ref["phi_gentle"]))
        zphi = (np.mean(r["phi_gentle"]) - np.mean(ref["phi_gentle"])) / sphi
        rows.append({"label": label, "np": r["np"], "grid": r["grid"],
                     "n_particles": r["n_particles"], "liggghts_s": r["liggghts_s"],
                     "wall_s": r["wall_s"], "speedup": ref["liggghts_s"] / r["liggghts_s"],
                     "particle_steps_per_s": r["particle_steps_per_s"],
                     "s_per_particle_step": r["s_per_particle_step"],
                     "phi_compacted": r["phi"], "phi_gentle_mean": float(np.mean(r["phi_gentle"])),
                     "z_phi": zphi if label != "np=1" else 0.0, "Z": r["Z"],
                     "F": float(np.mean(r["F"])), "F_sem": _sem(r["F"]),
                     "z_F": zF if label != "np=1" else 0.0,
                     "dr_nm": float(np.median(r["dr"]) * 1e9),
                     "z_dr": zdr if label != "np=1" else 0.0,
                     "retimed_compact_s": retimed.get(label),
                     "retimed_speedup": retimed["np=1"] / retimed[label] if retimed else None})
    head = (f"{'run':<18}{'N':>6}{'LIGGGHTS s':>11}{'speed-up':>9}{'Mpart-step/s':>13}"
            f"{'phi_c':>8}{'phi_g':>8}{'z_phi':>7}{'Z':>6}{'F':>8}{'+-':>7}{'z_F':>6}"
            f"{'dr nm':>7}{'z_dr':>6}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['label']:<18}{r['n_particles']:>6}{r['liggghts_s']:>11.1f}{r['speedup']:>9.2f}"
              f"{r['particle_steps_per_s'] / 1e6:>13.2f}{r['phi_compacted']:>8.4f}"
              f"{r['phi_gentle_mean']:>8.4f}{r['z_phi']:>7.2f}{r['Z']:>6.2f}{r['F']:>8.4f}"
              f"{r['F_sem']:>7.4f}{r['z_F']:>6.2f}{r['dr_nm']:>7.2f}{r['z_dr']:>6.2f}")
    if retimed:
        print(f"interleaved re-timing of the compaction segment, best of {args.retime}: " +
              ", ".join(f"{k} {v:.1f} s (x{retimed['np=1'] / v:.2f})"
                        for k, v in retimed.items()))
    # z_phi is printed but not part of the verdict: phi over the gentle taps of one pack hardly
    # moves, so its tap-to-tap spread is far below the pack-to-pack scatter (~0.003 in the
    # knob map) that a different rank count's chaotic trajectory amounts to
    agree = all(abs(r[k]) < 2.0 for r in rows for k in ("z_F", "z_dr")
                if math.isfinite(r[k]))
    dphi = max(abs(r["phi_gentle_mean"] - rows[0]["phi_gentle_mean"]) for r in rows)
    print(f"F and displacement agree within 2 standard errors: {agree}; largest phi "
          f"difference {dphi:.1e}")
    proj = projection(rows, res["np=1"])
    name = "mpi_quick" if args.quick else "mpi"
    with open(out / f"{name}.json", "w") as fh:
        json.dump({"meta": {"scene": scene, "compact_taps": compact, "gentle_taps": gentle,
                            "load_average": os.getloadavg(), "agree": agree}, "rows": rows,
                   "projection": proj}, fh, indent=1, default=float)
    _plot(rows, res, out / f"{name}.png")
    print(f"wrote {out / (name + '.json')} and {out / (name + '.png')}")
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def retime(res: dict, work: Path, rounds: int) -> dict[str, float]:
    """Best LIGGGHTS time of each run's compaction segment, re-run in interleaved rounds."""
    from taplab.workflow import liggghts

    if rounds < 1:
        return {}
    best: dict[str, float] = {}
    for _ in range(rounds):
        for label, r in res.items():
            seg = r["root"] / "stages" / "01-compact" / "seg0000"
            launcher = liggghts.Launcher.default(r["np"])
            t0 = time.perf_counter()
            liggghts.run_deck(launcher, seg / "deck.in")
            best[label] = min(best.get(label, float("inf")), time.perf_counter() - t0)
    return best


def projection(rows: list[dict], one: dict) -> dict:
    """Cost of the full 30 x 10 x 2 mm cell from the measured cost per particle-step.

    Bead count: the cell volume at phi = 0.60 over the mean bead volume (45 um). Steps per
    tap: as measured here for the scaled default (E = 10 MPa, 3 cycles, quiet relaxation),
    and from the Rayleigh time for 100 cycles (the paper's 100 ms tap) plus a 5 ms
    relaxation at E = 100 MPa and at real glass (63 GPa), dt = 0.15 t_R. Core-seconds scale
    with particle-steps at the one-rank cost measured here; the parallel efficiency measured
    at 2 ranks is applied to every rank count (an assumption: at ~10^4 beads per rank LIGGGHTS'
    domain decomposition is usually that efficient or better).
    """
    from taplab.workflow.scene import Beads

    d = 45e-6
    n_cell = 0.60 * 30e-3 * 10e-3 * 2e-3 / (math.pi / 6 * d**3)
    c1 = one["liggghts_s"] / (one["n_particles"] * one["steps"])  # s per particle-step, 1 rank
    two = next((r for r in rows if r["np"] == 2 and r["grid"] == "auto"), None)
    eff = two["speedup"] / 2.0 if two else 1.0
    beads = Beads()
    cases = {"scaled default (measured steps/tap)": one["steps_per_tap"]}
    for label, e in (("E = 100 MPa, 100 cycles", 1e8), ("real glass 63 GPa, 100 cycles", 63e9)):
        dt = 0.15 * beads.rayleigh_time_s(e)
        cases[label] = (100e-3 + 5e-3) / dt
    out = {"n_beads": n_cell, "s_per_particle_step_1rank": c1, "parallel_efficiency_2": eff,
           "cases": {}}
    print(f"\nprojection, full cell: {n_cell:.3g} beads, {c1:.3g} s per particle-step on one "
          f"core, parallel efficiency {eff:.2f} (measured at 2 ranks)")
    print(f"{'case':<40}{'steps/tap':>11}{'core-h/tap':>12}{'h/tap @1024':>13}"
          f"{'days/1e4 taps @1024':>21}")
    for label, steps in cases.items():
        core_h = n_cell * steps * c1 / eff / 3600.0
        out["cases"][label] = {"steps_per_tap": steps, "core_hours_per_tap": core_h}
        print(f"{label:<40}{steps:>11.3g}{core_h:>12.3g}{core_h / 1024:>13.3g}"
              f"{core_h / 1024 * 1e4 / 24:>21.3g}")
    return out


def _plot(rows, res, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    a1.bar([r["label"] for r in rows], [r["particle_steps_per_s"] / 1e6 for r in rows])
    a1.set_ylabel("throughput (10^6 particle-steps / s)")
    a1.set_title("LIGGGHTS throughput by ranks and grid")
    for label, r in res.items():
        a2.plot(np.arange(1, len(r["F"]) + 1), r["F"], "o-", label=label)
    a2.set_xlabel("gentle tap")
    a2.set_ylabel("yield fraction F per tap")
    a2.set_title("Yield fraction: 1 vs 2 ranks")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
