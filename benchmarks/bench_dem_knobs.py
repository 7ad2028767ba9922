"""The DEM cost-error map: what each scaling knob costs in wall time and in accuracy.

Run:  .venv/bin/python benchmarks/bench_dem_knobs.py [--quick] [--knobs E,dt,...]

``--quick`` (15 runs, the reference being 14x the default's cost) took ~8 min on this shared
2-core machine at a load of 3-5; rerunning with the same ``--work`` reuses finished runs.

Every configuration runs the same small protocol on the real LIGGGHTS: a prepared pack,
``--compact`` strong (300 nm) taps, then ``--gentle`` gentle (50 nm) taps whose every rest state
is kept with its contacts. One knob at a time is moved away from the base setting (the shipped
default: E = 10 MPa, dt = 0.15 t_R, 3 cycles at 1 kHz, fundamental only, quiet at 1e-8 m g' d);
``reference`` moves all of them to the stiffest, finest values affordable here:

    E = 100 MPa (1e9 Pa is LIGGGHTS' SI limit without hard_particles, and 10x dearer again),
    dt = 0.05 t_R, 6 cycles per tap, quiet at 1e-9 m g' d, the base window.

Knobs: Young's modulus ``E``; time step ``dt`` (fraction of the Rayleigh time); ``cycles`` per
tap; vibration ``freq`` at fixed peak acceleration (amplitude scaled as 1/f^2); ``quiet``
(relaxation criterion); ``window`` (lateral size and height in bead diameters, own preparation);
``harmonics`` of the square wave (full run only). MPI ranks: benchmarks/bench_mpi.py.

All configurations of one window start from ONE prepared pack (prepared at the base setting and
placed in the stage cache under each configuration's preparation key): the map measures the
taps, not the preparation, and the packs differ only through what the knob does.

Observables, each against the reference run:
  phi      phi_bulk after the compaction (absolute difference)
  Z        mean pair coordination 2 N_pairs / N after the compaction (relative difference)
  KS       Kolmogorov-Smirnov distance between the normal-force distributions f / <f> of
           the gentle rest states (pooled), in [0, 1]
  F        mean yield fraction per gentle tap (old contacts that slid or opened, the model's
           F), from ``taplab.analysis`` (relative difference)
  dr       median non-affine displacement per gentle tap (relative, log-normal-ish: ratio)
F, dr and KS leave out the first SKIP_GENTLE = 2 gentle taps: after the strong taps, stiff or
fine-step runs yield ~all contacts at the first one or two gentle taps before F settles.
Each has a statistical error from the spread over the gentle taps (F, dr) or from the finite
sample (KS: the 95% two-sample critical distance), printed next to it: a difference below it
is noise, not a bias of the knob.

Cost is counted in particle-steps of the tap stages (beads x DEM steps), which is what LIGGGHTS'
time is proportional to at fixed bead count and does not depend on how loaded the shared
machine is; LIGGGHTS' own time for the tap stages (``record.json`` of each segment) is printed
next to it.
Prints a table and writes benchmarks/out/dem_knobs.json and dem_knobs.png (cost per knob and
the Pareto plot: wall time against the error in F of every configuration).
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
OUT = HERE / "out"

BASE_SCENE = {
    "cell": {"window_x_diameters": 5.0, "window_y_diameters": 5.0,
             "fill_height_diameters": 5.0},
    "vibration": {"waveform": "square", "frequency_hz": 1000.0, "cycles": 3, "harmonics": 1},
    "relaxation": {"quiet_ratio": 1e-8, "max_s": 5e-3},
    "beads": {"youngs_modulus_pa": 1e7},
    "numerics": {"dt_fraction": 0.15},
}
STRONG, GENTLE = 300e-9, 50e-9
SKIP_GENTLE = 2  # gentle taps left out of F, dr and KS: the transient after the strong taps

# knob -> (path in the scene, values, reference value); the base value is always included
KNOBS: dict[str, tuple[tuple[str, str], list, object]] = {
    "E": (("beads", "youngs_modulus_pa"), [5e6, 1e7, 3e7, 1e8], 1e8),
    "dt": (("numerics", "dt_fraction"), [0.05, 0.1, 0.15, 0.25], 0.05),
    "cycles": (("vibration", "cycles"), [1, 2, 3, 6], 6),
    "freq": (("vibration", "frequency_hz"), [1000.0, 2000.0, 4000.0], 1000.0),
    "quiet": (("relaxation", "quiet_ratio"), [1e-7, 1e-8, 1e-9], 1e-9),
    "window": (("cell", "window_x_diameters"), [5.0, 6.0, 8.0], 8.0),
    "harmonics": (("vibration", "harmonics"), [1, 3], 1),
}
QUICK_KNOBS = ["E", "dt", "cycles", "freq", "quiet"]


def scene_with(knob: str | None, value, base: dict | None = None) -> dict:
    """The base scene with one knob set (``window`` sets the height to the same value)."""
    scene = copy.deepcopy(base or BASE_SCENE)
    if knob == "reference":
        for k in ("E", "dt", "cycles", "quiet"):
            (sec, key), _vals, ref = KNOBS[k]
            scene[sec][key] = ref
        return scene
    if knob is None:
        return scene
    (sec, key), _vals, _ref = KNOBS[knob]
    scene[sec][key] = value
    if knob == "window":
        scene["cell"]["window_y_diameters"] = value
        scene["cell"]["fill_height_diameters"] = value
    return scene


def amplitudes(scene: dict) -> tuple[float, float]:
    """Strong and gentle amplitudes at the base peak acceleration (a = A w^2 fixed)."""
    s = (1000.0 / scene["vibration"]["frequency_hz"]) ** 2
    return STRONG * s, GENTLE * s


def protocol_doc(scene: dict, compact: int, gentle: int) -> dict:
    strong, weak = amplitudes(scene)
    return {"name": "bench-knobs", "scene": scene, "stages": [
        {"kind": "prepare"},
        {"kind": "compact", "amplitude_m": strong, "taps": compact, "restart_every": compact,
         "keep_particles": "last", "keep_contacts": "last"},
        {"kind": "gentle", "amplitude_m": weak, "taps": gentle, "restart_every": gentle,
         "keep_particles": "all", "keep_contacts": "all"}]}


def seed_preparation(proto, base_proto, cache: Path, work: Path, np_ranks: int) -> None:
    """Make ``proto``'s preparation the base one: run it once, file it under both keys."""
    import dataclasses

    from taplab.workflow import stagecache
    from taplab.workflow.runner import Runner, RunOptions

    prep_run = work / f"prep-{base_proto.stage_hash(0)}"
    if not (prep_run / "summary.json").exists():
        prep_only = dataclasses.replace(base_proto, stages=base_proto.stages[:1])
        Runner(prep_only, prep_run, RunOptions(np=np_ranks, progress=False)).run()
    # a no-op when the cache holds that key already
    stagecache.store(cache, proto.stage_hash(0), prep_run / "stages" / "00-prepare")


def stage_time(root: Path, first_stage: int = 1) -> float:
    """LIGGGHTS seconds of the stages from ``first_stage`` on (from each segment's record)."""
    total = 0.0
    for rec in sorted((root / "stages").glob("*/seg*/record.json")):
        idx = int(rec.parent.parent.name.split("-")[0])
        if idx >= first_stage:
            total += json.loads(rec.read_text())["liggghts_s"]
    return total


def observables(root: Path) -> dict:
    """phi, Z, the pooled f/<f> sample, F per gentle tap and median displacement per tap."""
    import numpy as np
    from taplab.analysis.dws import relative_displacements
    from taplab.analysis.pipeline.analyze import analyze_run
    from taplab.workflow.rundata import RunData

    analyze_run(root, figures=False)
    run = RunData(root)
    taps = run.summary["taps"]
    compact = [t for t in taps if t["stage"] == "compact"]
    gentle = [t for t in taps if t["stage"] == "gentle"]
    lx = run.window_size()[0]
    # the model's F: the fraction of the contacts present before a tap that yielded (slid or
    # opened), each counted once
    F = [t["sliding_fraction"] for t in gentle if t.get("sliding_fraction") is not None]
    fn_pool, dr_med = [], []
    with run:
        g = run.state(compact[-1]["index"])
        n = len(g.read("particles/id"))
        z = 2.0 * len(g.read("pairs/id_i")) / n
        prev = g
        for t in gentle:
            cur = run.state(t["index"])
            fn = np.linalg.norm(cur.read("pairs/force_normal"), axis=1)
            fn_pool.append(fn / fn.mean())
            ia = np.argsort(prev.read("particles/id"))
            ib = np.argsort(cur.read("particles/id"))
            x0 = prev.read("particles/position")[ia]
            x1 = cur.read("particles/position")[ib]
            dr, _ = relative_displacements(x0, x1, period=lx)
            dr_med.append(float(np.median(np.linalg.norm(dr, axis=1))))
            prev = cur
    # the first gentle taps after the strong ones are a transient (in stiff or fine-step runs
    # ~all contacts yield at the first one or two, then F settles): they are left out
    skip = SKIP_GENTLE if len(F) > SKIP_GENTLE + 1 else 0
    return {"phi": compact[-1]["phi_bulk"], "Z": z, "fn": np.concatenate(fn_pool[skip:]),
            "F": np.asarray(F[skip:], float), "dr": np.asarray(dr_med[skip:]),
            "F_all": [float(f) for f in F], "n_particles": n,
            "steps_per_tap": float(np.mean([t["steps"] for t in gentle])),
            "tap_steps": int(sum(t["steps"] for t in compact + gentle))}


def run_config(label: str, scene: dict, args, cache: Path, work: Path, base_doc: dict,
               np_ranks: int = 1) -> dict:
    """Run one configuration (prepared pack shared with the base) and return its record."""
    from taplab.workflow import protocol
    from taplab.workflow.runner import Runner, RunOptions

    doc = protocol_doc(scene, args.compact, args.gentle)
    proto = protocol.from_dict(doc)
    bscene = copy.deepcopy(base_doc["scene"])
    bscene["cell"] = copy.deepcopy(scene["cell"])  # a window has its own preparation
    base_proto = protocol.from_dict({**base_doc, "scene": bscene})
    seed_preparation(proto, base_proto, cache, work, np_ranks)
    out = work / label
    t0 = time.perf_counter()
    summary = Runner(proto, out, RunOptions(np=np_ranks, progress=False)).run()
    wall = time.perf_counter() - t0
    obs = observables(out)
    obs.update(label=label, wall_s=wall, liggghts_s=stage_time(out),
               dt_s=summary["timestep_s"], np=np_ranks)
    return obs


def compare(obs: dict, ref: dict) -> dict:
    """Errors of ``obs`` against ``ref`` with the statistical error of each difference."""
    import numpy as np
    from scipy import stats

    def sem(x):
        x = np.asarray(x, float)
        return float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")

    ks = float(stats.ks_2samp(obs["fn"], ref["fn"]).statistic)
    n1, n2 = len(obs["fn"]), len(ref["fn"])
    # 95% critical two-sample distance; contacts of successive rest states are correlated
    # (the same network), so the effective sample is smaller and this is a lower bound
    ks_crit = 1.358 * math.sqrt((n1 + n2) / (n1 * n2))
    fo, fr = float(np.mean(obs["F"])), float(np.mean(ref["F"]))
    do, dref = float(np.median(obs["dr"])), float(np.median(ref["dr"]))
    return {
        "phi_err": obs["phi"] - ref["phi"],
        "Z_rel_err": obs["Z"] / ref["Z"] - 1.0,
        "ks": ks, "ks_noise": ks_crit,
        "F": fo, "F_rel_err": fo / fr - 1.0 if fr > 0 else float("nan"),
        "F_rel_noise": math.hypot(sem(obs["F"]), sem(ref["F"])) / fr if fr > 0 else float("nan"),
        "dr_nm": do * 1e9, "dr_ratio": do / dref if dref > 0 else float("nan"),
        # standard error of a median ~ 1.25 x that of a mean, relative to the reference median
        "dr_rel_noise": 1.2533 * math.hypot(sem(obs["dr"]), sem(ref["dr"])) / dref
        if dref > 0 else float("nan"),
    }


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(12, 5))
    knobs = sorted({r["knob"] for r in rows if r["knob"] not in ("base", "reference")})
    for k in knobs:
        mine = sorted((r for r in rows if r["knob"] == k), key=lambda r: r["mpart_steps"])
        a1.plot([r["mpart_steps"] for r in mine], [abs(r["F_rel_err"]) + 1e-3 for r in mine],
                "o-", label=k)
        for r in mine:
            a1.annotate(f"{r['value']:g}", (r["mpart_steps"], abs(r["F_rel_err"]) + 1e-3),
                        fontsize=7)
    for r in rows:
        if r["knob"] in ("base", "reference"):
            a1.plot(r["mpart_steps"], abs(r["F_rel_err"]) + 1e-3, "k*", ms=12)
            a1.annotate(r["knob"], (r["mpart_steps"], abs(r["F_rel_err"]) + 1e-3))
    noise = [r["F_rel_noise"] for r in rows if math.isfinite(r["F_rel_noise"])]
    if noise:
        a1.axhline(float(sum(noise) / len(noise)), color="grey", ls=":",
                   label="statistical error of F (mean)")
    a1.set_xscale("log")
    a1.set_yscale("log")
    a1.set_xlabel("cost of the tap stages (10^6 particle-steps)")
    a1.set_ylabel("|relative error of the yield fraction F| (+1e-3)")
    a1.set_title("Cost and error of each knob (vs the reference)")
    a1.legend(fontsize=8)
    # Pareto front over all configurations: cost against the largest error of F, KS
    pts = sorted(rows, key=lambda r: r["mpart_steps"])
    err = [max(abs(r["F_rel_err"]), r["ks"]) + 1e-3 for r in pts]
    a2.scatter([r["mpart_steps"] for r in pts], err, c="C0")
    for r, e in zip(pts, err, strict=True):
        a2.annotate(r["label"], (r["mpart_steps"], e), fontsize=6)
    front, best = [], float("inf")
    for r, e in zip(pts, err, strict=True):
        if e < best:
            front.append((r["mpart_steps"], e))
            best = e
    a2.step([f[0] for f in front], [f[1] for f in front], "r-", where="post",
            label="Pareto front")
    a2.set_xscale("log")
    a2.set_yscale("log")
    a2.set_xlabel("cost of the tap stages (10^6 particle-steps)")
    a2.set_ylabel("max(|rel. error of F|, KS distance of f/<f>) (+1e-3)")
    a2.set_title("Pareto plot of all configurations")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help="knobs E, dt, cycles, freq, quiet with 4 strong and 6 gentle taps")
    ap.add_argument("--knobs", default=None,
                    help=f"comma-separated subset of {','.join(KNOBS)} (default: all, or the "
                    "quick set with --quick)")
    ap.add_argument("--compact", type=int, default=None, help="strong taps (default 8, quick 4)")
    ap.add_argument("--gentle", type=int, default=None, help="gentle taps (default 12, quick 6)")
    ap.add_argument("--no-reference", action="store_true",
                    help="skip the all-fine reference run: errors are then against each "
                    "knob's finest value only")
    ap.add_argument("--work", default=None, help="keep run directories here (default: temp)")
    ap.add_argument("--out", default=str(OUT), help="where the JSON and PNG go")
    args = ap.parse_args(argv)
    args.compact = args.compact or (4 if args.quick else 8)
    args.gentle = args.gentle or (6 if args.quick else 12)
    knobs = (args.knobs.split(",") if args.knobs else
             (QUICK_KNOBS if args.quick else list(KNOBS)))
    for k in knobs:
        if k not in KNOBS:
            ap.error(f"--knobs: unknown knob {k!r} (known: {', '.join(KNOBS)})")
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="taplab-knobs-"))
    work.mkdir(parents=True, exist_ok=True)
    cache = work / "cache"
    os.environ["TAPLAB_CACHE"] = str(cache)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    base_doc = protocol_doc(scene_with(None, None), args.compact, args.gentle)

    configs: list[tuple[str, str, object, dict]] = [("base", "base", None, scene_with(None, None))]
    for k in knobs:
        (sec, key), vals, _ref = KNOBS[k]
        base_val = BASE_SCENE[sec][key]
        for v in vals:
            if v != base_val:
                configs.append((f"{k}={v:g}", k, v, scene_with(k, v)))
    if not args.no_reference:
        configs.append(("reference", "reference", None, scene_with("reference", None)))

    results: dict[str, dict] = {}
    for label, knob, value, scene in configs:
        t0 = time.perf_counter()
        obs = run_config(label, scene, args, cache, work, base_doc)
        obs.update(knob=knob, value=value if value is not None else float("nan"))
        results[label] = obs
        print(f"  ran {label:<16} {time.perf_counter() - t0:7.1f} s  (LIGGGHTS taps "
              f"{obs['liggghts_s']:.1f} s, {obs['n_particles']} beads)", file=sys.stderr,
              flush=True)

    rows = []
    for label, obs in results.items():
        knob = obs["knob"]
        if knob in ("base", "reference") or args.no_reference or knob == "window":
            # a window is its own system: compare it with the largest window of the sweep
            if knob == "window":
                ref_label = f"window={KNOBS['window'][2]:g}"
            elif args.no_reference:
                ref_label = "base"
            else:
                ref_label = "reference"
        else:
            ref_label = "reference"
        if knob not in ("base", "reference", "window") and args.no_reference:
            (_s, _k), _v, refv = KNOBS[knob]
            cand = f"{knob}={refv:g}"
            ref_label = cand if cand in results else "base"
        ref = results.get(ref_label, results["base"])
        row = {"label": label, "knob": knob, "value": obs["value"], "ref": ref_label,
               "n_particles": obs["n_particles"], "dt_s": obs["dt_s"],
               "steps_per_tap": obs["steps_per_tap"], "liggghts_s": obs["liggghts_s"],
               "wall_s": obs["wall_s"], "phi": obs["phi"], "Z": obs["Z"],
               "mpart_steps": obs["n_particles"] * obs["tap_steps"] / 1e6,
               "F_per_tap": obs["F_all"],
               "cost_ratio": (obs["n_particles"] * obs["tap_steps"]) / (
                   results["base"]["n_particles"] * results["base"]["tap_steps"]),
               "time_ratio": obs["liggghts_s"] / results["base"]["liggghts_s"],
               **compare(obs, ref)}
        rows.append(row)

    head = (f"{'config':<16}{'ref':>11}{'N':>5}{'steps/tap':>10}{'Mp-steps':>9}{'x base':>7}"
            f"{'t_taps s':>9}"
            f"{'phi':>7}{'dphi':>8}{'Z':>6}{'dZ/Z':>7}{'KS':>6}{'KS95':>6}{'F':>7}"
            f"{'dF/F':>7}{'noise':>7}{'dr nm':>7}{'dr/ref':>7}{'noise':>7}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['label']:<16}{r['ref']:>11}{r['n_particles']:>5}{r['steps_per_tap']:>10.0f}"
              f"{r['mpart_steps']:>9.1f}{r['cost_ratio']:>7.2f}{r['liggghts_s']:>9.1f}"
              f"{r['phi']:>7.4f}"
              f"{r['phi_err']:>8.4f}{r['Z']:>6.2f}{r['Z_rel_err']:>7.3f}{r['ks']:>6.3f}"
              f"{r['ks_noise']:>6.3f}{r['F']:>7.4f}{r['F_rel_err']:>7.2f}"
              f"{r['F_rel_noise']:>7.2f}{r['dr_nm']:>7.2f}{r['dr_ratio']:>7.2f}"
              f"{r['dr_rel_noise']:>7.2f}")
    meta = {"base_scene": BASE_SCENE, "strong_m": STRONG, "gentle_m": GENTLE,
            "compact_taps": args.compact, "gentle_taps": args.gentle, "knobs": knobs,
            "quick": args.quick, "reference": None if args.no_reference else
            scene_with("reference", None), "load_average": os.getloadavg()}
    name = "dem_knobs_quick" if args.quick else "dem_knobs"
    with open(out / f"{name}.json", "w") as fh:
        json.dump({"meta": meta, "rows": rows}, fh, indent=1, default=float)
    plot(rows, out / f"{name}.png")
    print(f"wrote {out / (name + '.json')} and {out / (name + '.png')}")
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
