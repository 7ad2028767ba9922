"""Stress the extremes: very soft and very stiff beads, the largest steps, large amplitudes,
tiny windows. For each case: does the run finish, and how healthy is its rest state?

Run:  .venv/bin/python benchmarks/bench_stability.py [--quick] [--cases a,b,...]

Each case is the small benchmark protocol of bench_dem_knobs.py (5 x 5 x 5 d, ``--compact``
strong taps, ``--gentle`` gentle taps) with one change. Cases of the base window start from
the base preparation (stage cache), so they stress the taps. Reported per case: status (ok or
the one-line error), phi_bulk and phi_surface at the end, the largest overlap of a kept
rest state of the taps as a fraction of the smaller radius (limit 5%), the kinetic energy
per bead after the last tap in units of m g' d (quiet below 1e-8), and the yield fraction F
of the gentle taps (old contacts that slid or opened).

Writes benchmarks/out/stability.json; STABILITY.md holds the findings of the last run.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE / "out"

# name -> (scene changes, strong amplitude m, gentle amplitude m)
CASES: dict[str, tuple[dict, float, float]] = {
    "base": ({}, 300e-9, 50e-9),
    "soft E=5e6": ({"beads": {"youngs_modulus_pa": 5e6}}, 300e-9, 50e-9),
    "stiff E=1e9": ({"beads": {"youngs_modulus_pa": 1e9}}, 300e-9, 50e-9),
    "dt=0.3 t_R (largest accepted)": ({"numerics": {"dt_fraction": 0.3}}, 300e-9, 50e-9),
    "soft E=5e6, dt=0.3": ({"beads": {"youngs_modulus_pa": 5e6},
                            "numerics": {"dt_fraction": 0.3}}, 300e-9, 50e-9),
    "dt=1.0 t_R (force_dt)": ({"numerics": {"dt_fraction": 1.0, "force_dt": True}},
                              300e-9, 50e-9),
    "strong 2 um": ({}, 2e-6, 300e-9),
    "strong 11 um (d/4, largest accepted)": ({}, 11e-6, 2e-6),
    "tiny window 4x4x3": ({"cell": {"window_x_diameters": 4.0, "window_y_diameters": 4.0,
                                    "fill_height_diameters": 3.0}}, 300e-9, 50e-9),
}
QUICK = ["base", "soft E=5e6", "stiff E=1e9", "dt=0.3 t_R (largest accepted)",
         "dt=1.0 t_R (force_dt)", "strong 11 um (d/4, largest accepted)", "tiny window 4x4x3"]


def _merge(a: dict, b: dict) -> dict:
    out = copy.deepcopy(a)
    for k, v in b.items():
        out[k] = {**out.get(k, {}), **v} if isinstance(v, dict) else v
    return out


def health(root: Path) -> dict:
    """Largest overlap / radius over kept states, final phi, final KE / (N m g' d), mean F."""
    import numpy as np
    from taplab.analysis.pipeline.analyze import analyze_run
    from taplab.workflow.rundata import RunData

    with RunData(root) as run:
        summary = run.summary
        params = run.params
        e_scale = params["scene"]["derived"]["energy_scale_j"]
        n = summary["n_particles"]
        worst = 0.0
        for g in run.iter_states():
            if g.key == 0:
                continue  # the prepared pack (shared with the base case), not this case's taps
            if not (g.is_group("pairs") and g.is_group("particles")) \
                    or not len(g.read("pairs/overlap")):
                continue
            r = dict(zip(g.read("particles/id").tolist(), g.read("particles/radius").tolist(),
                         strict=True))
            ri = np.array([r[i] for i in g.read("pairs/id_i").tolist()])
            rj = np.array([r[i] for i in g.read("pairs/id_j").tolist()])
            worst = max(worst, float(np.max(g.read("pairs/overlap") / np.minimum(ri, rj))))
    F = float("nan")
    try:
        analyze_run(root, figures=False)
        s2 = RunData(root).summary
        vals = [t["sliding_fraction"] for t in s2["taps"]
                if t["stage"] == "gentle" and t.get("sliding_fraction") is not None]
        F = float(np.mean(vals)) if vals else float("nan")
    except Exception as exc:  # analysis of a broken pack is itself a finding
        F = float("nan")
        print(f"    analyze failed: {exc}", file=sys.stderr)
    last = summary["taps"][-1]
    return {"phi_bulk": last["phi_bulk"], "phi_surface": last["phi_surface"],
            "max_overlap_ratio": worst,
            "ke_ratio": last["kinetic_energy_J"] / (n * e_scale), "F": F,
            "dt_over_rayleigh": params["scene"]["derived"]["dt_over_rayleigh"],
            "gamma_strong": params["stages"][1]["gamma"], "n_particles": n}


def main(argv: list[str] | None = None) -> int:
    from bench_dem_knobs import BASE_SCENE, protocol_doc, seed_preparation, stage_time
    from taplab.workflow import protocol
    from taplab.workflow.errors import InputError, SimulationError
    from taplab.workflow.runner import Runner, RunOptions

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"cases {', '.join(QUICK)}; 2 strong "
                    "and 3 gentle taps")
    ap.add_argument("--cases", default=None, help="semicolon-separated case names (default all)")
    ap.add_argument("--compact", type=int, default=None, help="strong taps (default 4)")
    ap.add_argument("--gentle", type=int, default=None, help="gentle taps (default 5)")
    ap.add_argument("--work", default=None, help="keep run directories here (default: temp)")
    ap.add_argument("--out", default=str(OUT), help="where the JSON goes")
    args = ap.parse_args(argv)
    compact = args.compact or (2 if args.quick else 4)
    gentle = args.gentle or (3 if args.quick else 5)
    names = args.cases.split(";") if args.cases else (QUICK if args.quick else list(CASES))
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="taplab-stab-"))
    work.mkdir(parents=True, exist_ok=True)
    cache = work / "cache"
    os.environ["TAPLAB_CACHE"] = str(cache)
    base = protocol.from_dict(protocol_doc(copy.deepcopy(BASE_SCENE), compact, gentle))
    rows = []
    for name in names:
        changes, strong, weak = CASES[name]
        doc = protocol_doc(_merge(BASE_SCENE, changes), compact, gentle)
        doc["stages"][1]["amplitude_m"] = strong
        doc["stages"][2]["amplitude_m"] = weak
        row: dict = {"case": name}
        t0 = time.perf_counter()
        try:
            proto = protocol.from_dict(doc)
            if "cell" not in changes:
                seed_preparation(proto, base, cache, work, 1)
            root = work / "".join(c if c.isalnum() else "_" for c in name)
            Runner(proto, root, RunOptions(progress=False)).run()
            row.update(status="ok", **health(root), liggghts_s=stage_time(root))
        except (SimulationError, InputError) as exc:
            row.update(status=str(exc).splitlines()[0][:160])
        row["wall_s"] = time.perf_counter() - t0
        rows.append(row)
        print(f"  {name:<40} {row['status'][:70]}  ({row['wall_s']:.0f} s)", file=sys.stderr,
              flush=True)
    print(f"{'case':<40}{'dt/tR':>6}{'Gamma':>7}{'phi_b':>7}{'phi_s':>7}{'ovl/r':>9}{'KE/mgd':>9}{'F':>7}"
          f"{'s':>6}  status")
    for r in rows:
        if r["status"] == "ok":
            r = {k: (float("nan") if v is None else v) for k, v in r.items()}
            print(f"{r['case']:<40}{r['dt_over_rayleigh']:>6.2f}{r['gamma_strong']:>7.1f}"
                  f"{r['phi_bulk']:>7.4f}{r['phi_surface']:>7.4f}{r['max_overlap_ratio']:>9.2e}{r['ke_ratio']:>9.1e}"
                  f"{r['F']:>7.3f}{r['wall_s']:>6.0f}  ok")
        else:
            print(f"{r['case']:<40}{'':>52}{r['wall_s']:>6.0f}  {r['status']}")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    name = "stability_quick" if args.quick else "stability"
    with open(out / f"{name}.json", "w") as fh:
        json.dump({"meta": {"compact": compact, "gentle": gentle}, "rows": rows}, fh, indent=1)
    print(f"wrote {out / (name + '.json')}")
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
