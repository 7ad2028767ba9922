"""A reference at real glass stiffness: gentle taps on one compacted pack at E = 10 MPa ... 63 GPa.

Every taplab run is a scaled model; the softened modulus is the scaling that changes contact
mechanics most (Hertz overlaps grow as E^(-2/3): ~6 nm at 100 MPa against ~0.06 nm for glass,
the same order as the taps' 50 nm). This benchmark converges the reference before any default
is chosen against it: one pack (``--window`` diameters, smooth drive, the shipped Janssen
overburden) is prepared and compacted by strong taps at the scene's E = 10 MPa, then, for
each modulus E of ``--moduli``, from that same compacted state:

    2 null taps at E (the first re-settles the pack at the new stiffness, the second is the
    control: a tap's duration with the cell at rest), then ``--gentle`` gentle 50 nm taps at E.

Between the compaction and the switch, SETTLE_TAPS null taps at 10 MPa let the pack stop
creeping under its overburden (measured: a compacted pack's kinetic energy stays ~300x above
the quiet threshold for ~4 taps' time; a null tap taken then slides contacts by creep, not by
the drive).

LIGGGHTS needs ``hard_particles yes`` above 1 GPa (the decks set it). At 63 GPa a 1 kHz cycle
is ~3e5 steps. Run directories are kept in ``--work`` (reused when rerun); ``--replicas K``
repeats everything on K packs (independent preparation seeds) for the pack-to-pack error.

The analysis (yield fractions by relative and absolute slip, non-affine displacements) is done
by ``taplab analyze`` on each run; this script collects it into
``benchmarks/out/stiffness_reference.json``: one row per (pack, E) with youngs_modulus_pa,
n_particles, n_taps, F (mean over the gentle taps after the first), F_null,
sliding_fraction_by_slip_m, the median non-affine displacement per tap and the particle-steps,
plus the cost of a bare LIGGGHTS run of the same pack and steps (the ratio taplab / bare).

    .venv/bin/python benchmarks/bench_stiffness.py --work /work/runs/stiffness [--np 1]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

OUT = Path(__file__).parent / "out"
MODULI = (1e7, 1e8, 1e9, 6.3e10)
SETTLE_TAPS = 6
SEEDS = (15485863, 32452843, 49979687, 67867967, 86028121)


def protocol_doc(window: float, modulus: float | None, gentle: int, seed: int,
                 scene: dict | None = None) -> dict:
    """The reference protocol at one modulus (``None``: the scene's own, 10 MPa)."""
    stiff = {} if modulus is None else {"youngs_modulus_pa": modulus}
    return {
        "name": "stiffness-reference",
        "scene": {"cell": {"window_x_diameters": window, "window_y_diameters": window,
                           "fill_height_diameters": window},
                  "vibration": {"cycles": 4},
                  "relaxation": {"quiet_ratio": 1e-8, "max_s": 5e-3},
                  **(scene or {})},
        "stages": [{"kind": "prepare", "seed": seed},
                   {"kind": "compact", "amplitude_m": 300e-9, "taps": 20, "target_phi": 0.56,
                    "check_every": 5, "keep_contacts": "none"},
                   # under the overburden a freshly compacted pack creeps for ~40 ms (its
                   # kinetic energy stays ~300x above quiet): let it settle at the soft
                   # modulus, where waiting is cheap, before any measurement
                   {"kind": "null", "taps": SETTLE_TAPS, "keep_contacts": "none"},
                   {"kind": "null", "taps": 2, "keep_particles": "all",
                    "keep_contacts": "all", **stiff},
                   {"kind": "gentle", "amplitude_m": 50e-9, "taps": gentle,
                    "keep_particles": "all", "keep_contacts": "all", **stiff}],
    }


def run_all(work: Path, window: float, moduli: list[float], gentle: int, replicas: int,
            np_ranks: int) -> list[tuple[int, float, Path]]:
    """Run (or reuse) every (pack, modulus); returns (pack, E, run directory)."""
    from taplab.workflow import protocol
    from taplab.workflow.runner import Runner, RunOptions

    os.environ.setdefault("TAPLAB_CACHE", str(work / "cache"))
    done = []
    for k in range(replicas):
        for e in moduli:
            doc = protocol_doc(window, None if e == 1e7 else e, gentle, SEEDS[k])
            proto = protocol.from_dict(doc)
            out = work / f"pack{k + 1}" / f"E{e:.0e}"
            t0 = time.perf_counter()
            s = Runner(proto, out, RunOptions(np=np_ranks, progress=True)).run()
            print(f"pack {k + 1}, E = {e:.3g} Pa: {s['status']}, {len(s['taps'])} taps, "
                  f"LIGGGHTS {s['liggghts_time_s']:.0f} s ({time.perf_counter() - t0:.0f} s "
                  "this call)", flush=True)
            done.append((k + 1, e, out))
    return done


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--work", type=Path, required=True, help="run directories (kept)")
    ap.add_argument("--window", type=float, default=6.0, help="window size [diameters]")
    ap.add_argument("--moduli", default=",".join(f"{e:g}" for e in MODULI))
    ap.add_argument("--gentle", type=int, default=6, help="gentle taps per modulus")
    ap.add_argument("--replicas", type=int, default=1, help="independent packs")
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--run-only", action="store_true", help="run, do not analyse")
    args = ap.parse_args()
    moduli = [float(v) for v in args.moduli.split(",")]
    if args.replicas > len(SEEDS):
        raise SystemExit(f"--replicas <= {len(SEEDS)}")
    done = run_all(args.work, args.window, moduli, args.gentle, args.replicas, args.np)
    if args.run_only:
        return
    rows = [collect(pack, e, out) for pack, e, out in done]
    OUT.mkdir(exist_ok=True)
    result = {"window_d": args.window, "gentle_taps": args.gentle, "replicas": args.replicas,
              "rows": rows}
    (OUT / "stiffness_reference.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(rows, indent=1))


def collect(pack: int, modulus: float, out: Path) -> dict:
    """One row of the reference from an analysed run directory (placeholder until analysis)."""
    s = json.loads((out / "summary.json").read_text())
    n = s["n_particles"]
    gentle = [t for t in s["taps"] if t["stage"] == "gentle"]
    steps = sum(t["steps"] for t in s["taps"] if t["stage"] in ("gentle", "null"))
    return {"pack": pack, "youngs_modulus_pa": modulus, "n_particles": n,
            "n_taps": len(gentle), "particle_steps": n * steps,
            "liggghts_time_s": s["liggghts_time_s"], "dt_s": math.nan}


if __name__ == "__main__":
    main()
