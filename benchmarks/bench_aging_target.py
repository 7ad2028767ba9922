"""The aging target: which scaling of ``aging.toml`` keeps its yield fraction within 10% of
the reference, and what 1000 gentle taps of it cost.

Run:  .venv/bin/python benchmarks/bench_aging_target.py [--gentle 12] [--configs base,E=3e7,...]

The cost-error map (bench_dem_knobs.py) runs a 138-bead pack, and there run-to-run scatter
of ~5% between packs hides knob effects below ~10%. This script measures on the aging scene
itself (1000 beads, 10 x 10 x 9 d, 2 cycles per tap) and takes that scatter out: the pack is
prepared and compacted ONCE with the shipped aging scene (its own strong-tap stage), and every
configuration starts its gentle taps from that same compacted pack. A configuration changes
only what happens during the gentle taps, so a difference of F is the knob's, up to the
tap-to-tap statistical error printed next to it.

Configurations (``--configs``, comma separated):

  base         aging.toml at the paper's 1 kHz (E = 10 MPa, dt = 0.15 t_R, 2 cycles, quiet
               1e-8; 300 and 50 nm); aging.toml as shipped is ``freq=250``
  E=<Pa>       Young's modulus of the gentle taps
  freq=<Hz>    drive frequency at the base peak acceleration (amplitude scaled as 1/f^2):
               a Hertzian pile's own frequencies scale as E^(1/3), so 1 kHz on 10 MPa beads is
               2.15x closer to the pile's resonance than 1 kHz on 100 MPa beads; at 465 Hz the
               soft pile sees the drive as the stiff one sees 1 kHz
  E=<Pa>+freq=<Hz>  both
  reference    E = 100 MPa, dt = 0.05 t_R, 6 cycles, quiet at 1e-9 m g' d (the map's reference)

The first SKIP_GENTLE gentle taps are a transient after the switch (overlaps re-equilibrate
when E changes) and are left out of F, as in the map. Cost is particle-steps per gentle tap;
the projected time of ``aging.toml`` (1000 gentle taps) uses this run's own LIGGGHTS speed
(particle-steps per second on one rank), which depends on the machine's load: the load average
is recorded. Writes benchmarks/out/aging_target.json and aging_target.png.
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import tempfile
import time
import tomllib
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
OUT = HERE / "out"
GENTLE_TAPS_OF_AGING = 1000
TARGET = 0.10  # |F / F_reference - 1| allowed by the target
BUDGET_S = 2 * 3600.0


def aging_doc() -> dict:
    """aging.toml with the paper's drive: 1 kHz, amplitudes at the shipped peak accelerations.

    The shipped file runs at a lower frequency with amplitudes scaled as 1/f^2; the map starts
    from the experiment's 1 kHz so that ``freq=<shipped>`` is the shipped protocol itself.
    """
    from importlib import resources

    path = resources.files("taplab.inputs") / "protocols" / "aging.toml"
    doc = tomllib.loads(path.read_text())
    vib = doc["scene"].setdefault("vibration", {})
    scale = (float(vib.get("frequency_hz", 1000.0)) / 1000.0) ** 2
    vib["frequency_hz"] = 1000.0
    for st in doc["stages"]:
        if "amplitude_m" in st:
            st["amplitude_m"] *= scale
    return doc


def config_scene(label: str, base_scene: dict) -> tuple[dict, float]:
    """The scene of one configuration and its gentle-amplitude factor."""
    scene = copy.deepcopy(base_scene)
    for sec in ("beads", "numerics", "vibration", "relaxation"):
        scene.setdefault(sec, {})
    scale = 1.0
    if label == "base":
        return scene, scale
    if label == "reference":
        scene["beads"]["youngs_modulus_pa"] = 1e8
        scene["numerics"]["dt_fraction"] = 0.05
        scene["vibration"]["cycles"] = 6
        scene["relaxation"]["quiet_ratio"] = 1e-9
        return scene, scale
    for part in label.split("+"):
        key, _, val = part.partition("=")
        if key == "E":
            scene["beads"]["youngs_modulus_pa"] = float(val)
        elif key == "freq":
            f0 = float(scene["vibration"].get("frequency_hz", 1000.0))
            scene["vibration"]["frequency_hz"] = float(val)
            scale *= (f0 / float(val)) ** 2
        elif key == "cycles":
            scene["vibration"]["cycles"] = int(val)
        else:
            raise SystemExit(f"--configs: unknown knob {key!r} in {label!r} "
                             "(known: base, reference, E=, freq=, cycles=)")
    return scene, scale


def build(doc: dict, scene: dict, gentle_amp: float, gentle: int, compact_taps: int):
    from taplab.workflow import protocol

    stages = [copy.deepcopy(s) for s in doc["stages"][:2]]
    stages[1]["taps"] = compact_taps
    stages[1].update(keep_particles="last", keep_contacts="last")
    stages.append({"kind": "gentle", "amplitude_m": gentle_amp, "taps": gentle,
                   "restart_every": gentle, "keep_particles": "all", "keep_contacts": "all"})
    return protocol.from_dict({"name": "bench-aging", "scene": scene, "stages": stages})


def stage_dir(proto, index: int) -> str:
    """The folder name of stage ``index`` in a run directory (layout: NN-kind)."""
    return f"{index:02d}-{proto.stages[index].kind}"


def main(argv: list[str] | None = None) -> int:
    from bench_dem_knobs import SKIP_GENTLE, compare, observables
    from taplab.workflow import stagecache
    from taplab.workflow.runner import Runner, RunOptions

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", default="base,E=3e7,freq=465,freq=250,reference",
                    help="comma-separated configurations (see the module docstring)")
    ap.add_argument("--gentle", type=int, default=12, help="gentle taps per configuration")
    ap.add_argument("--compact", type=int, default=None,
                    help="strong taps (default: aging.toml's, stopped at its target phi)")
    ap.add_argument("--np", type=int, default=1, help="MPI ranks of every run")
    ap.add_argument("--work", default=None, help="keep run directories here (default: temp; "
                    "rerunning with the same --work reuses finished runs)")
    ap.add_argument("--out", default=str(OUT), help="where the JSON and PNG go")
    args = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="taplab-aging-"))
    work.mkdir(parents=True, exist_ok=True)
    cache = work / "cache"
    os.environ["TAPLAB_CACHE"] = str(cache)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    doc = aging_doc()
    gentle_amp = next(s["amplitude_m"] for s in doc["stages"] if s["kind"] == "gentle")
    compact_taps = args.compact or doc["stages"][1]["taps"]
    labels = args.configs.split(",")
    if "base" not in labels:
        labels.insert(0, "base")
    if "reference" not in labels:
        labels.append("reference")
    protos = {}
    for lab in labels:
        scene, scale = config_scene(lab, doc["scene"])
        protos[lab] = build(doc, scene, gentle_amp * scale, args.gentle, compact_taps)

    results: dict[str, dict] = {}
    base_proto = protos["base"]
    for lab in labels:
        proto = protos[lab]
        if lab != "base":
            # the gentle taps of every configuration start from the base's compacted pack
            for i in (0, 1):
                src = work / "base" / "stages" / stage_dir(base_proto, i)
                if not (src / "done").exists():
                    raise SystemExit(f"the base run's stage {src} is not finished")
                stagecache.store(cache, proto.stage_hash(i), src)
        t0 = time.perf_counter()
        summary = Runner(proto, work / lab, RunOptions(np=args.np, progress=False)).run()
        wall = time.perf_counter() - t0
        obs = observables(work / lab)
        gentle_s = sum(json.loads(p.read_text())["liggghts_s"] for p in
                       (work / lab / "stages" / stage_dir(proto, 2)).glob("seg*/record.json"))
        obs.update(label=lab, wall_s=wall, gentle_liggghts_s=gentle_s,
                   dt_s=summary["timestep_s"])
        results[lab] = obs
        print(f"  ran {lab:<18} {wall:7.1f} s wall, gentle taps {gentle_s:7.1f} s of LIGGGHTS",
              file=sys.stderr, flush=True)

    ref = results["reference"]
    base = results["base"]
    rows = []
    for lab in labels:
        obs = results[lab]
        cmp = compare(obs, ref)
        n = obs["n_particles"]
        pstep = n * obs["steps_per_tap"]
        rate = pstep * args.gentle / obs["gentle_liggghts_s"]  # particle-steps per s
        proj = GENTLE_TAPS_OF_AGING * pstep / rate
        rows.append({
            "label": lab, "n_particles": n, "steps_per_tap": obs["steps_per_tap"],
            "cost_x_base": pstep / (base["n_particles"] * base["steps_per_tap"]),
            "gentle_liggghts_s": obs["gentle_liggghts_s"], "particle_steps_per_s": rate,
            "aging_1000_taps_h": proj / 3600.0,
            "F": cmp["F"], "F_rel_err": cmp["F_rel_err"], "F_rel_noise": cmp["F_rel_noise"],
            "ks": cmp["ks"], "ks_noise": cmp["ks_noise"], "dr_nm": cmp["dr_nm"],
            "dr_ratio": cmp["dr_ratio"], "F_per_tap": obs["F_all"],
            "within_target": abs(cmp["F_rel_err"]) <= TARGET,
            "within_budget": proj <= BUDGET_S})

    head = (f"{'config':<20}{'steps/tap':>10}{'x base':>8}{'s/tap':>8}{'1000 taps h':>12}"
            f"{'F':>8}{'dF/F':>8}{'noise':>7}{'KS':>7}{'KS95':>6}{'dr nm':>7}{'dr/ref':>7}")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['label']:<20}{r['steps_per_tap']:>10.0f}{r['cost_x_base']:>8.2f}"
              f"{r['gentle_liggghts_s'] / args.gentle:>8.2f}{r['aging_1000_taps_h']:>12.2f}"
              f"{r['F']:>8.4f}{r['F_rel_err']:>8.3f}{r['F_rel_noise']:>7.3f}{r['ks']:>7.3f}"
              f"{r['ks_noise']:>6.3f}{r['dr_nm']:>7.2f}{r['dr_ratio']:>7.2f}")
    meta = {"aging_scene": doc["scene"], "gentle_taps": args.gentle,
            "compact_taps": compact_taps, "np": args.np,
            "skip_gentle": SKIP_GENTLE,
            "target_rel_F": TARGET, "budget_s": BUDGET_S, "load_average": os.getloadavg(),
            "base_phi_compacted": base["phi"]}
    with open(out / "aging_target.json", "w") as fh:
        json.dump({"meta": meta, "rows": rows}, fh, indent=1, default=float)
    plot(rows, out / "aging_target.png")
    print(f"wrote {out / 'aging_target.json'} and {out / 'aging_target.png'}")
    return 0


def plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
    for r in rows:
        c = "C2" if r["within_target"] and r["within_budget"] else "C3"
        a1.errorbar(r["aging_1000_taps_h"], r["F_rel_err"], yerr=r["F_rel_noise"], fmt="o",
                    color=c)
        a1.annotate(r["label"], (r["aging_1000_taps_h"], r["F_rel_err"]), fontsize=8)
    a1.axhspan(-TARGET, TARGET, color="0.9", label="within 10% of the reference")
    a1.axvline(BUDGET_S / 3600.0, color="k", ls=":", label="2 h budget")
    a1.set_xscale("log")
    a1.xaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    a1.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    a1.set_xticks([1, 2, 5, 10, 20])
    a1.set_xlabel("projected time of 1000 gentle taps (h, 1 rank, this load)")
    a1.set_ylabel("F / F_reference - 1")
    a1.legend(fontsize=8)
    for r in rows:
        a2.plot(range(1, len(r["F_per_tap"]) + 1), r["F_per_tap"], "o-", ms=3, label=r["label"])
    a2.set_xlabel("gentle tap (from the shared compacted pack)")
    a2.set_ylabel("yield fraction F")
    a2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
