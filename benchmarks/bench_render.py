"""Frame time of ``taplab render`` against pack size, up to 50,000 beads.

    .venv/bin/python benchmarks/bench_render.py [--sizes 1000,5000,20000,50000] [--repeat 2]

For each size a SYNTHETIC rest state (jittered cubic lattice of 45 µm beads, contacts between
lattice neighbours, exponential |f_n|, ~5 nm random displacements) is written to a run.h5
with the layout of workflow/layout.py. Each scene is then timed as ``taplab render`` runs it:
read what the scene needs (``prepare``), build the actors (``draw``) and render the 800 x 800
frame off-screen (``screenshot``). The clip plane is the default (half the pack along y).
The pile scene is timed with glyph spheres and with imposters. Prints a table and writes
benchmarks/out/bench_render.png and .json.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import h5py
import numpy as np
from taplab.analysis import scene_render
from taplab.analysis import scenes as sc
from taplab.analysis.pipeline import render as cr
from taplab.analysis.pipeline import runview as rv
from taplab.workflow import store

OUT = Path(__file__).parent / "out"
RADIUS = 22.5e-6


def write_synthetic_run(root: Path, n_target: int, seed: int = 1) -> int:
    """A SYNTHETIC two-state run (taps 0 and 1) of about ``n_target`` beads; returns n."""
    rng = np.random.default_rng(seed)
    # A slab as thin as the simulated cell window: 8 beads thick, 2 : 1 height to width.
    ny = 8
    nx = max(2, round((n_target / (2 * ny)) ** 0.5))
    nz = max(2, round(n_target / (nx * ny)))
    spacing = 2.1 * RADIUS
    grid = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                    axis=-1).reshape(-1, 3)
    pos = (grid + 0.5) * spacing + rng.uniform(-0.01, 0.01, grid.shape) * RADIUS
    n = len(pos)
    lin = np.arange(n).reshape(nx, ny, nz)
    pairs = np.concatenate([np.column_stack([lin[:-1].ravel(), lin[1:].ravel()]),
                            np.column_stack([lin[:, :-1].ravel(), lin[:, 1:].ravel()]),
                            np.column_stack([lin[:, :, :-1].ravel(), lin[:, :, 1:].ravel()])])
    ids = np.arange(1, n + 1, dtype=np.int64)
    root.mkdir(parents=True, exist_ok=True)
    store.write_json_atomic(root / "params.json", {"synthetic": True, "scene": {"cell": {
        "window_x_m": nx * spacing, "window_y_m": ny * spacing, "fill_height_m": nz * spacing,
        "walls": ["bottom", "y_lo", "y_hi"]}}})
    with h5py.File(root / "run.h5", "w") as h5:
        for tap in (0, 1):
            if tap:
                pos = pos + rng.normal(0, 5e-9, pos.shape)
            g = h5.create_group(f"states/{tap:06d}")
            g.attrs["tap"] = tap
            p = g.create_group("particles")
            store.put(p, "id", ids, "1")
            store.put(p, "position", pos, "m")
            store.put(p, "radius", np.full(n, RADIUS), "m")
            store.put(p, "velocity", np.zeros((n, 3)), "m/s")
            c = g.create_group("pairs")
            store.put(c, "id_i", ids[pairs[:, 0]], "1")
            store.put(c, "id_j", ids[pairs[:, 1]], "1")
            store.put(c, "pos_i", pos[pairs[:, 0]], "m")
            store.put(c, "pos_j", pos[pairs[:, 1]], "m")
            fn = np.zeros((len(pairs), 3))
            fn[:, 2] = rng.exponential(1e-7, len(pairs))
            store.put(c, "force_normal", fn, "N")
            a = h5.create_group(f"analysis/yields/{tap:06d}")
            store.put(a, "slid", rng.random(len(pairs)) < 0.05, "1")
    return n


CASES = (("pile", "glyph"), ("pile", "imposter"), ("forces", "auto"), ("sliding", "auto"),
         ("displacement", "auto"))


def time_frame(run: rv.RunView, scene: str, beads: str, size: tuple[int, int]) -> dict:
    opts = cr.RenderOptions(scene, bead_style=beads, size=size)
    t0 = time.perf_counter()
    frame, spec = cr.prepare(run, 1, opts)
    t1 = time.perf_counter()
    plotter = scene_render.offscreen_plotter(size)
    try:
        stats = scene_render.draw(plotter, frame, spec)
        t2 = time.perf_counter()
        img = plotter.screenshot(return_img=True)
        t3 = time.perf_counter()
    finally:
        plotter.close()
    assert np.asarray(img).std() > 5, "blank frame"
    return {"read_s": t1 - t0, "draw_s": t2 - t1, "render_s": t3 - t2, "frame_s": t3 - t0,
            "drawn": stats.get("drawn", stats["beads"])}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sizes", default="1000,5000,20000,50000",
                    help="comma-separated target bead counts")
    ap.add_argument("--repeat", type=int, default=2, help="frames per case; the fastest counts")
    ap.add_argument("--size", type=int, default=800, help="frame width and height, pixels")
    args = ap.parse_args()
    sizes = [int(s) for s in args.sizes.split(",")]
    ok, why = scene_render.can_render()
    if not ok:
        print(f"cannot render off-screen here: {why}", file=sys.stderr)
        return 1
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for target in sizes:
            root = Path(tmp) / f"run{target}"
            n = write_synthetic_run(root, target)
            with rv.RunView(root) as run:
                # The run-wide scales are computed once per run, then read from their cache.
                t0 = time.perf_counter()
                rv.colour_ranges(run, "force")
                rv.colour_ranges(run, "displacement")
                scan = (time.perf_counter() - t0) / len(run.taps())
                print(f"{n:>7d} run-wide scales: {scan:.3f} s per kept state, once per run",
                      flush=True)
                for scene, beads in CASES:
                    best = min((time_frame(run, scene, beads, (args.size, args.size))
                                for _ in range(args.repeat)), key=lambda r: r["frame_s"])
                    rows.append({"n_beads": n, "scene": scene, "beads": beads,
                                 "scale_scan_s_per_state": scan, **best})
                    r = rows[-1]
                    print(f"{n:>7d} {scene:>12s} {beads:>8s}  read {r['read_s']:6.3f} s  "
                          f"draw {r['draw_s']:6.3f} s  render {r['render_s']:6.3f} s  "
                          f"frame {r['frame_s']:6.3f} s  ({int(r['drawn'])} drawn)",
                          flush=True)
    OUT.mkdir(exist_ok=True)
    store.write_json_atomic(OUT / "bench_render.json",
                            {"frame_px": args.size, "cpu_count": os.cpu_count(), "rows": rows})
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6, 4.2))
    for scene, beads in CASES:
        sel = [r for r in rows if r["scene"] == scene and r["beads"] == beads]
        label = scene if beads == "auto" else f"{scene} ({beads})"
        ax.plot([r["n_beads"] for r in sel], [r["frame_s"] for r in sel], "o-", label=label)
    ax.axhline(3.0, color="grey", ls="--", lw=1)
    ax.text(0.02, 0.9, "dashed: target of a few seconds per frame", color="grey", fontsize=8,
            transform=ax.transAxes)
    ax.axvline(sc.GLYPH_LIMIT, color="grey", ls=":", lw=1)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("beads in the pack (half shown: clip at mid-thickness)")
    ax.set_ylabel(f"frame time, {args.size}x{args.size} px [s]")
    ax.set_title("taplab render: read + build + off-screen render (EGL)")
    ax.yaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.yaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(OUT / "bench_render.png", dpi=120)
    print(f"wrote {OUT / 'bench_render.png'} and {OUT / 'bench_render.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
