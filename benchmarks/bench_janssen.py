"""How much of a pile's weight the glass walls carry: Janssen's law measured in a DEM column.

The window's overburden stands for the 2 cm of wet pile above the probe. Whether that pile
loads the probe with its full buoyant weight (hydrostatic, ~177 Pa) or the cell's walls carry
most of it (Janssen, a few tens of Pa) depends on how much wall friction a tapped column
mobilises. This benchmark measures it: a column between two glass walls ``--thickness``
diameters apart (periodic across the width, the same beads, walls and friction as the
shipped scene), ``--height`` diameters tall, free surface. From the wall contacts of its rest
states it splits the load into the floor's share W_b and the side walls' share, and solves
Janssen's

    W_b / W = (lambda / H) (1 - exp(-H / lambda)),   lambda = D_h / (4 mu_w K),  D_h = 2 t

(two parallel plates t apart) for lambda, hence mu_w K, after the preparation, after strong
taps and after gentle taps. With that mu_w K the real 10 x 2 mm cell's pressure at the probe
depth follows (taplab.workflow.overburden). Writes benchmarks/out/janssen.json.

    .venv/bin/python benchmarks/bench_janssen.py            # ~25 min on one core
    .venv/bin/python benchmarks/bench_janssen.py --np 2
"""

from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
from scipy.optimize import brentq

OUT = Path(__file__).parent / "out"


def floor_share_to_lambda(share: float, height: float) -> float:
    """lambda (same unit as ``height``) with (lambda / H)(1 - exp(-H / lambda)) = share."""
    if not 0.0 < share < 1.0:
        return math.inf if share >= 1.0 else 0.0

    def f(lam: float) -> float:
        return lam / height * -math.expm1(-height / lam) - share

    return brentq(f, 1e-6 * height, 1e6 * height)


def wall_split(h5, tap: int, floor_z: float, diameter: float) -> dict[str, float]:
    """Vertical load on the floor and on the side walls at the rest state after ``tap``.

    The wall compute gives the force on each bead at each wall contact; a contact point less
    than a quarter diameter above the floor belongs to the floor.
    """
    g = h5[f"states/{tap:06d}/walls"]
    fz = g["force"][()][:, 2]
    zc = g["pos_contact"][()][:, 2]
    bottom = np.abs(zc - floor_z) < 0.25 * diameter
    return {"floor_N": float(fz[bottom].sum()), "sides_N": float(fz[~bottom].sum()),
            "n_floor": int(bottom.sum()), "n_sides": int((~bottom).sum())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thickness", type=float, default=6.0, help="wall gap [bead diameters]")
    ap.add_argument("--width", type=float, default=6.0, help="periodic width [diameters]")
    ap.add_argument("--height", type=float, default=36.0, help="fill height [diameters]")
    ap.add_argument("--taps", type=int, default=5, help="strong taps, then gentle taps")
    ap.add_argument("--np", type=int, default=1)
    ap.add_argument("--out", type=Path, default=None, help="run directory (kept; default: a "
                    "temporary one)")
    args = ap.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="taplab-janssen-"))
    os.environ.setdefault("TAPLAB_CACHE", str(scratch / "cache"))

    import h5py
    from taplab.workflow import overburden, protocol
    from taplab.workflow.runner import Runner, RunOptions
    from taplab.workflow.scene import Scene

    doc = {"name": "janssen-column",
           "scene": {"cell": {"window_x_diameters": args.width,
                              "window_y_diameters": args.thickness,
                              "fill_height_diameters": args.height,
                              "lid_pressure_pa": 0.0},
                     "relaxation": {"quiet_ratio": 1e-8, "max_s": 10e-3}},
           "stages": [{"kind": "prepare"},
                      {"kind": "compact", "amplitude_m": 300e-9, "taps": args.taps,
                       "keep_particles": "last", "keep_contacts": "last"},
                      {"kind": "gentle", "amplitude_m": 50e-9, "taps": args.taps,
                       "keep_particles": "last", "keep_contacts": "last"}]}
    proto = protocol.from_dict(doc)
    out = args.out or scratch / "run"
    s = Runner(proto, out, RunOptions(np=args.np, progress=True)).run()
    scene = proto.scene
    d = scene.beads.diameter_m
    t_gap = args.thickness * d
    d_h = 2.0 * t_gap  # parallel plates: 4 A / P with P the two walls only
    rows = []
    with h5py.File(out / "run.h5") as h5:
        for label, tap in (("prepared", 0), ("after strong taps", args.taps),
                           ("after gentle taps", 2 * args.taps)):
            split = wall_split(h5, tap, 0.0, d)
            pos = h5[f"states/{tap:06d}/particles/position"][()]
            rad = h5[f"states/{tap:06d}/particles/radius"][()]
            weight = float(np.sum(scene.beads.density_kg_m3 * 4 / 3 * math.pi * rad**3)
                           ) * scene.gravity
            height = float(np.max(pos[:, 2] + rad))
            total = split["floor_N"] + split["sides_N"]
            # at rest the walls carry the whole buoyant weight: a check of the split
            split["walls_over_weight"] = abs(total) / weight
            share = split["floor_N"] / total
            lam = floor_share_to_lambda(share, height)
            mu_k = d_h / (4.0 * lam) if math.isfinite(lam) and lam > 0 else 0.0
            c = scene.cell
            rho = scene.beads.density_kg_m3 - scene.fluid.density_kg_m3
            p_real = overburden.pressure("janssen", c.probe_depth_m, c.overburden_phi, rho,
                                         9.80665, c.real_width_m, c.real_thickness_m, mu_k)
            rows.append({"state": label, "tap": tap, "weight_N": weight, **split,
                         "floor_share": share, "sides_share": split["sides_N"] / total,
                         "height_m": height, "height_d": height / d,
                         "lambda_m": lam, "lambda_d": lam / d, "mu_w_K": mu_k,
                         "real_cell_pressure_at_probe_pa": p_real})
            r = rows[-1]
            print(f"{label:>18}: floor carries {share:.3f} of the weight, side walls "
                  f"{r['sides_share']:.3f}; H = {r['height_d']:.1f} d, lambda = "
                  f"{r['lambda_d']:.1f} d, mu_w K = {mu_k:.3f} -> real cell at "
                  f"{c.probe_depth_m * 100:.0f} cm: {p_real:.1f} Pa (walls carry "
                  f"{split['walls_over_weight']:.4f} of the weight)", flush=True)
    hydro = overburden.pressure("hydrostatic", scene.cell.probe_depth_m,
                                scene.cell.overburden_phi,
                                scene.beads.density_kg_m3 - scene.fluid.density_kg_m3, 9.80665,
                                0.01, 0.002, 0.0)
    shipped = Scene()  # the column runs with a free surface; the default scene has the lid
    result = {"n_particles": s["n_particles"], "thickness_d": args.thickness,
              "width_d": args.width, "fill_height_d": args.height, "taps": args.taps,
              "friction": scene.beads.friction, "hydraulic_diameter_m": d_h,
              "hydrostatic_at_probe_pa": hydro,
              "shipped_janssen_at_probe_pa": shipped.lid_pressure(),
              "shipped_mu_w_K": shipped.cell.janssen_mu_k,
              "liggghts_time_s": s["liggghts_time_s"], "rows": rows}
    OUT.mkdir(exist_ok=True)
    (OUT / "janssen.json").write_text(json.dumps(result, indent=2))
    print(f"hydrostatic at the probe: {hydro:.1f} Pa; the shipped Janssen default "
          f"(mu_w K = {result['shipped_mu_w_K']:.2f}): {result['shipped_janssen_at_probe_pa']:.1f}"
          f" Pa -> {OUT / 'janssen.json'}")


if __name__ == "__main__":
    main()
