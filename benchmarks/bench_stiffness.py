"""A reference at real glass stiffness: gentle taps on one compacted pack at E = 10 MPa ... 63 GPa.

Every taplab run is a scaled model; the softened modulus is the scaling that changes contact
mechanics most (Hertz overlaps grow as E^(-2/3): ~6 nm at 100 MPa against ~0.06 nm for glass,
the same order as the taps' 50 nm). This benchmark converges the reference before any default
is chosen against it: the reference pack of ``refpack`` (6 x 6 x 6 diameters, smooth drive,
the shipped Janssen overburden) is prepared and compacted by strong taps at the scene's
E = 10 MPa and left to stop creeping; then, for each modulus E of ``--moduli``, from that same
state: 2 null taps at E (the first re-settles the pack at the new stiffness, the second is
the control: a tap's duration with the cell at rest), then 6 gentle 50 nm taps at E.

LIGGGHTS needs ``hard_particles yes`` above 1 GPa (the decks set it). At 63 GPa a 1 kHz cycle
is ~3e5 steps. Run directories are kept in ``--work`` (reused when rerun); ``--replicas K``
repeats everything on K packs (independent preparation seeds).

Writes ``benchmarks/out/stiffness_reference.json``: one row per (pack, E) with
youngs_modulus_pa, n_particles, n_taps, F (mean over the gentle taps after the first), F_null,
sliding_fraction_by_slip_m, the median non-affine displacement per tap, particle-steps and
LIGGGHTS seconds; per E the mean over packs; the exponent of the displacements in E, beside
the -2/3 a Hertz overlap at fixed force would give (``hertz_assumption``: what an elastic
displacement would follow); and the cost of a taplab tap against a bare LIGGGHTS run of the
same restart and steps (``--bare``).

    .venv/bin/python benchmarks/bench_stiffness.py --work /work/runs/stiffness --replicas 2
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import refpack

OUT = Path(__file__).parent / "out"
MODULI = (1e7, 1e8, 1e9, 6.3e10)


def run_dir(work: Path, pack: int, modulus: float) -> Path:
    return work / f"pack{pack}" / f"E{modulus:.0e}"


def run_all(work: Path, window: float, moduli: list[float], gentle: int, replicas: int,
            np_ranks: int) -> list[tuple[int, float, Path]]:
    """Run (or reuse) every (pack, modulus); returns (pack, E, run directory)."""
    from taplab.workflow import protocol
    from taplab.workflow.runner import Runner, RunOptions

    os.environ.setdefault("TAPLAB_CACHE", str(work / "cache"))
    done = []
    for k in range(replicas):
        for e in moduli:
            doc = refpack.protocol_doc(window, None if e == 1e7 else e, gentle,
                                       refpack.SEEDS[k])
            out = run_dir(work, k + 1, e)
            t0 = time.perf_counter()
            s = Runner(protocol.from_dict(doc), out, RunOptions(np=np_ranks)).run()
            print(f"pack {k + 1}, E = {e:.3g} Pa: {s['status']}, {len(s['taps'])} taps, "
                  f"LIGGGHTS {s['liggghts_time_s']:.0f} s ({time.perf_counter() - t0:.0f} s "
                  "this call)", flush=True)
            done.append((k + 1, e, out))
    return done


def collect(work: Path, moduli: list[float], replicas: int) -> list[tuple[int, float, Path]]:
    """The complete runs already in ``work`` (nothing is run); a missing one is reported."""
    done = []
    for k in range(replicas):
        for e in moduli:
            out = run_dir(work, k + 1, e)
            if refpack.is_complete(out):
                done.append((k + 1, e, out))
            else:
                print(f"pack {k + 1}, E = {e:.3g} Pa: not complete, left out", flush=True)
    return done


def summarise(rows: list[dict]) -> dict:
    """Per modulus: mean and pack-to-pack sem of F, the slip fractions, the displacement;
    and the power law of the displacement in E."""
    per_e: dict[str, dict] = {}
    for e in sorted({r["youngs_modulus_pa"] for r in rows}):
        sel = [r for r in rows if r["youngs_modulus_pa"] == e]
        keys = sel[0]["sliding_fraction_by_slip_m"].keys()
        per_e[f"{e:g}"] = {
            "packs": len(sel), "F_mean": float(np.mean([r["F"] for r in sel])),
            "F_sem": refpack.sem([r["F"] for r in sel]),
            "F_null_mean": float(np.mean([r["F_null"] for r in sel if r["F_null"] is not None]
                                         or [np.nan])),
            "sliding_fraction_by_slip_m": {k: float(np.mean([r["sliding_fraction_by_slip_m"][k]
                                                             for r in sel])) for k in keys},
            "median_nonaffine_displacement_m": float(np.mean(
                [r["median_nonaffine_displacement_m"] for r in sel])),
            "particle_steps_per_tap": float(np.mean([r["particle_steps"] / (r["n_taps"] + 3)
                                                     for r in sel])),
        }
    es = np.array([float(k) for k in per_e])
    dr = np.array([v["median_nonaffine_displacement_m"] for v in per_e.values()])
    ok = np.isfinite(dr) & (dr > 0)
    slope = float(np.polyfit(np.log(es[ok]), np.log(dr[ok]), 1)[0]) if ok.sum() >= 2 else None
    return {"per_modulus": per_e, "displacement_exponent_in_E": slope,
            "hertz_assumption": -2.0 / 3.0}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="run directories (kept)")
    ap.add_argument("--window", type=float, default=6.0, help="window size [diameters]")
    ap.add_argument("--moduli", default=",".join(f"{e:g}" for e in MODULI))
    ap.add_argument("--gentle", type=int, default=refpack.GENTLE, help="gentle taps per E")
    ap.add_argument("--replicas", type=int, default=1, help="independent packs")
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--run-only", action="store_true", help="run, do not analyse")
    ap.add_argument("--collect", action="store_true",
                    help="run nothing: analyse the complete runs already in --work")
    ap.add_argument("--bare", action="store_true", help="also time one taplab tap against a "
                    "bare LIGGGHTS run of the same restart and steps (10 MPa and 100 MPa)")
    args = ap.parse_args()
    moduli = [float(v) for v in args.moduli.split(",")]
    if args.replicas > len(refpack.SEEDS):
        raise SystemExit(f"--replicas <= {len(refpack.SEEDS)}")
    done = (collect(args.work, moduli, args.replicas) if args.collect else
            run_all(args.work, args.window, moduli, args.gentle, args.replicas, args.np))
    if args.run_only:
        return
    rows = []
    for pack, e, out in done:
        obs = refpack.observe(out)
        obs.pop("fn_over_mean")
        rows.append({"pack": pack, "youngs_modulus_pa": e, **obs})
        print(f"pack {pack} E = {e:8.3g} Pa: F = {obs['F']:.3f} (null {obs['F_null']}), "
              f"by slip {obs['sliding_fraction_by_slip_m']}, median dr = "
              f"{obs['median_nonaffine_displacement_m']:.3g} m, "
              f"{obs['particle_steps']:.3g} particle-steps", flush=True)
    result = {"window_d": args.window, "gentle_taps": args.gentle, "replicas": args.replicas,
              "rows": rows, **summarise(rows)}
    if args.bare:
        result["bare_liggghts"] = {}
        for e in (1e7, 1e8):
            seg = run_dir(args.work, 1, e) / "stages" / "04-gentle" / "seg0000"
            rec = json.loads((seg / "record.json").read_text())
            t = refpack.time_against_bare(seg, rec["taps"][0]["steps"])
            result["bare_liggghts"][f"{e:g}"] = t
            print(f"E = {e:g}: one taplab tap {t['taplab_s']:.2f} s, bare LIGGGHTS "
                  f"{t['bare_s']:.2f} s, ratio {t['ratio']:.3f}", flush=True)
    elif args.collect and (OUT / "stiffness_reference.json").is_file():
        # the timing against a bare run is measured once (--bare); a --collect of the same
        # window keeps it
        old = json.loads((OUT / "stiffness_reference.json").read_text())
        if "bare_liggghts" in old and old.get("window_d") == args.window:
            result["bare_liggghts"] = old["bare_liggghts"]
    OUT.mkdir(exist_ok=True)
    (OUT / "stiffness_reference.json").write_text(json.dumps(result, indent=1))
    print(json.dumps(summarise(rows), indent=1))


if __name__ == "__main__":
    main()
