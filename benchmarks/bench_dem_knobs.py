"""The DEM cost-error map on the smooth-drive scene: what each scaled knob costs and changes.

Every taplab run is a scaled model of the experiment. This map measures, knob by knob, the
cost and the change of the observables of gentle taps, against the reference at real glass
stiffness (``bench_stiffness.py``), on the same packs: each configuration probes the very
compacted state the reference probed (``refpack``: prepare, compact and settle once per pack;
a knob that changes the scene gets that prefix through the stage cache), so a knob's effect
is a paired difference, and its pack-to-pack error comes from ``--packs`` independent seeds.

Base (the shipped scene): E = 10 MPa, dt = 0.15 t_R, 4 cycles at 1 kHz under raised-cosine
ramps of 1 cycle, fundamental of the square wave, Janssen overburden (94 Pa), quiet at
1e-8 m g' d, a 6 x 6 x 6-diameter window. Knobs (one at a time):

    E        100 MPa, 1 GPa (the reference's own runs), 63 GPa = the reference
    cycles   10, 40 cycles per tap
    envelope hann; none (the kicked drive)
    freq     250 Hz at the same peak acceleration (amplitude x 16)
    lid      0 (free surface), hydrostatic (177 Pa): on the compacted pack, and on a pack
             compacted under that lid ("/own", not paired)
    dt       0.05 t_R
    quiet    1e-9 m g' d
    rerun    the base again, on today's decks (the round-off floor of a paired difference)
    rolling  rolling friction 0.05 (cdt)
    damping  restitution 0.1 (a wetter contact)

Observables per configuration (means over the gentle taps after the first): F, the
fractions by absolute slip (1e-10, 1e-9, 1e-8 m), F of the null-tap control, the median
non-affine displacement per tap, the compaction over the gentle taps, the KS distance of
f/<f> to the reference; cost in particle-steps of the probe taps and their LIGGGHTS seconds.

    .venv/bin/python benchmarks/bench_dem_knobs.py --work /work/runs/stiffness --packs 2

``--work`` is the stiffness reference's directory (its cache holds the packs' prefixes and
its runs are the E rows); configurations go to ``WORK/knobs/packK/LABEL``. Writes
``benchmarks/out/dem_knobs.json`` and ``dem_knobs.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import refpack

OUT = Path(__file__).parent / "out"
REFERENCE_E = 6.3e10

#: label -> (scene tables merged into the base scene, probe amplitude factor); a label ending
#: in "/own" prepares and compacts its own pack under its scene (not paired: the lid changes
#: the compaction too)
KNOBS: dict[str, tuple[dict, float]] = {
    "cycles=10": ({"vibration": {"cycles": 10}}, 1.0),
    "cycles=40": ({"vibration": {"cycles": 40}}, 1.0),
    "envelope=hann": ({"vibration": {"envelope": "hann"}}, 1.0),
    "envelope=none": ({"vibration": {"envelope": "none"}}, 1.0),
    "freq=250Hz": ({"vibration": {"frequency_hz": 250.0}}, 16.0),
    "lid=0": ({"cell": {"lid_pressure_pa": 0.0}}, 1.0),
    "lid=hydrostatic": ({"cell": {"overburden": "hydrostatic"}}, 1.0),
    "lid=0/own": ({"cell": {"lid_pressure_pa": 0.0}}, 1.0),
    "lid=hydrostatic/own": ({"cell": {"overburden": "hydrostatic"}}, 1.0),
    "dt=0.05": ({"numerics": {"dt_fraction": 0.05}}, 1.0),
    "quiet=1e-9": ({"relaxation": {"quiet_ratio": 1e-9}}, 1.0),
    # the base scene again, with the decks of today's templates: the reference's prefix was
    # run by older decks that rounded the comoving forces to 15 digits, so this row is the
    # floor below which a paired difference is round-off amplified by the packs' chaos
    "rerun": ({}, 1.0),
    "rolling=0.05": ({"beads": {"rolling_friction": 0.05}}, 1.0),
    "restitution=0.1": ({"beads": {"restitution": 0.1}}, 1.0),
}
E_ROWS = (1e7, 1e8, 1e9, REFERENCE_E)


def run_knob(work: Path, pack: int, label: str, window: float, gentle: int) -> Path:
    """Run (or reuse) one knob on one pack; its prefix is the base run's."""
    from taplab.workflow import protocol
    from taplab.workflow.runner import Runner, RunOptions

    scene, amp_factor = KNOBS[label]
    seed = refpack.SEEDS[pack - 1]
    doc = refpack.protocol_doc(window, None, gentle, seed, scene=scene,
                               gentle_amplitude=50e-9 * amp_factor)
    proto = protocol.from_dict(doc)
    base = work / f"pack{pack}" / "E1e+07"
    if not label.endswith("/own"):
        refpack.inject_prefix(Path(os.environ["TAPLAB_CACHE"]), base, proto)
    out = work / "knobs" / f"pack{pack}" / label.replace("/", "-")
    t0 = time.perf_counter()
    s = Runner(proto, out, RunOptions(progress=False)).run()
    print(f"pack {pack} {label}: {s['status']}, LIGGGHTS {s['liggghts_time_s']:.0f} s "
          f"({time.perf_counter() - t0:.0f} s this call)", flush=True)
    return out


def ks_distance(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Two-sample KS distance and its 95 % critical value (a lower bound: the contacts of
    successive states are correlated)."""
    from scipy import stats

    d = float(stats.ks_2samp(a, b).statistic)
    return d, 1.358 * math.sqrt((len(a) + len(b)) / (len(a) * len(b)))


def paired(rows: dict[str, dict[int, dict]], label: str, key, base: str) -> dict:
    """The knob's effect on ``key`` as the mean over packs of (knob - base) and its sem."""
    diffs = [key(rows[label][p]) - key(rows[base][p]) for p in rows[label] if p in rows[base]]
    return {"mean": float(np.mean(diffs)) if diffs else None, "sem": refpack.sem(diffs),
            "per_pack": diffs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="the stiffness reference's "
                    "directory (its packs and cache)")
    ap.add_argument("--packs", type=int, default=2)
    ap.add_argument("--window", type=float, default=6.0)
    ap.add_argument("--gentle", type=int, default=refpack.GENTLE)
    ap.add_argument("--knobs", default=",".join(KNOBS), help="comma-separated labels")
    ap.add_argument("--run-only", action="store_true")
    ap.add_argument("--collect", action="store_true",
                    help="run nothing: tabulate the complete runs already in --work")
    args = ap.parse_args()
    os.environ.setdefault("TAPLAB_CACHE", str(args.work / "cache"))
    labels = [k for k in args.knobs.split(",") if k]
    unknown = [k for k in labels if k not in KNOBS]
    if unknown:
        raise SystemExit(f"unknown knobs {unknown}; known: {', '.join(KNOBS)}")
    dirs: dict[str, dict[int, Path]] = {}
    for pack in range(1, args.packs + 1):
        base = args.work / f"pack{pack}" / "E1e+07"
        if not (base / "summary.json").is_file():
            raise SystemExit(f"{base} missing: run bench_stiffness.py --replicas "
                             f"{args.packs} first")
        for e in E_ROWS:
            d = args.work / f"pack{pack}" / f"E{e:.0e}"
            if refpack.is_complete(d):
                dirs.setdefault(f"E={e:g}", {})[pack] = d
        for label in labels:
            if args.collect:
                d = args.work / "knobs" / f"pack{pack}" / label.replace("/", "-")
                if refpack.is_complete(d):
                    dirs.setdefault(label, {})[pack] = d
                continue
            dirs.setdefault(label, {})[pack] = run_knob(args.work, pack, label, args.window,
                                                        args.gentle)
    if args.run_only:
        return
    rows = {label: {p: refpack.observe(d) for p, d in by.items()} for label, by in dirs.items()}
    ref_label = f"E={REFERENCE_E:g}"
    base_label = "E=1e+07"
    table = []
    for label, by in rows.items():
        entry: dict = {"label": label, "packs": sorted(by)}
        mean = {k: float(np.mean([r[k] for r in by.values()]))
                for k in ("F", "median_nonaffine_displacement_m", "dphi_com_gentle",
                          "particle_steps", "liggghts_time_s", "steps_per_gentle_tap")}
        entry.update(mean)
        entry["F_null"] = float(np.mean([r["F_null"] for r in by.values()
                                         if r["F_null"] is not None] or [np.nan]))
        entry["sliding_fraction_by_slip_m"] = {
            k: float(np.mean([r["sliding_fraction_by_slip_m"][k] for r in by.values()]))
            for k in ("1e-10", "1e-09", "1e-08")}
        base_cost = np.mean([rows[base_label][p]["particle_steps"] for p in by])
        entry["cost_vs_base"] = mean["particle_steps"] / base_cost
        entry["effect_on_F"] = paired(rows, label, lambda r: r["F"], base_label)
        entry["effect_on_F_1nm"] = paired(rows, label,
                                          lambda r: r["sliding_fraction_by_slip_m"]["1e-09"],
                                          base_label)
        if ref_label in rows:
            entry["error_F_vs_reference"] = paired(rows, label, lambda r: r["F"], ref_label)
            entry["error_F_1nm_vs_reference"] = paired(
                rows, label, lambda r: r["sliding_fraction_by_slip_m"]["1e-09"], ref_label)
            entry["displacement_ratio_vs_reference"] = float(np.mean(
                [by[p]["median_nonaffine_displacement_m"]
                 / rows[ref_label][p]["median_nonaffine_displacement_m"]
                 for p in by if p in rows[ref_label]] or [np.nan]))
            pool = [p for p in by if p in rows[ref_label]]
            if pool:
                ks, crit = ks_distance(np.concatenate([by[p]["fn_over_mean"] for p in pool]),
                                       np.concatenate([rows[ref_label][p]["fn_over_mean"]
                                                       for p in pool]))
                entry["ks_fn_vs_reference"], entry["ks_crit95"] = ks, crit
        table.append(entry)
        ef = entry.get("error_F_vs_reference", {})
        print(f"{label:>16}: F = {entry['F']:.3f} (null {entry['F_null']:.3f}), "
              f"F(>1 nm) = {entry['sliding_fraction_by_slip_m']['1e-09']:.3f}, "
              f"dr = {entry['median_nonaffine_displacement_m']:.3g} m, "
              f"dphi = {entry['dphi_com_gentle']:+.1e}, cost x{entry['cost_vs_base']:.2f}"
              + (f", F - F_ref = {ef['mean']:+.3f} +- {ef['sem']:.3f}" if ef else ""),
              flush=True)
    OUT.mkdir(exist_ok=True)
    (OUT / "dem_knobs.json").write_text(json.dumps({"window_d": args.window,
                                                    "packs": args.packs, "rows": table},
                                                   indent=1))
    _figure(table, ref_label)


def _figure(table: list[dict], ref_label: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for e in table:
        err = e.get("error_F_vs_reference", {})
        if err.get("mean") is None:
            continue
        ax.errorbar(e["cost_vs_base"], err["mean"], yerr=err["sem"] if np.isfinite(
            err["sem"]) else None, fmt="o", ms=4)
        ax.annotate(e["label"], (e["cost_vs_base"], err["mean"]), fontsize=7,
                    xytext=(3, 3), textcoords="offset points")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("cost per probe [particle-steps, x the base]")
    ax.set_ylabel(f"F - F({ref_label}) [1], mean over packs")
    ax.set_title("cost-error map of gentle taps against real glass stiffness", fontsize=9)
    fig.tight_layout()
    fig.savefig(OUT / "dem_knobs.png", dpi=120)


if __name__ == "__main__":
    main()
