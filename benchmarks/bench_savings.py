"""What each skipping saves, as a ratio measured within one invocation.

Run:  .venv/bin/python benchmarks/bench_savings.py [--quick] [--only quiet,cache,dumps,overhead]

quiet     relaxation until the pile is quiet (the shipped loop, quiet at 1e-8 m g' d, cap 5 ms)
          against a fixed relaxation to the cap (quiet_ratio 1e-30: never quiet) and against a
          fixed 20 ms (the Relaxation default cap); the ratio is of DEM steps per tap (the work:
          same beads), LIGGGHTS times are shown; and the change of phi and of the yield
          fraction that the early stop causes.
cache     a second protocol sharing preparation and compaction with a first one: run with the
          stage cache (both stages reused) against a fresh directory with the cache off.
dumps     a gentle stage keeping every rest state (particles + contacts, so the contact
          computes exist in the deck) against keeping only the last one.
overhead  the default protocol (``--quick``: its scene with 5 strong, 10 gentle, 1 reset tap):
          wall time of Runner.run() against the sum of LIGGGHTS' own times; the rest is
          rendering decks, parsing dumps, HDF5 and Python. ``taplab analyze`` is timed apart.

Prints a table and writes benchmarks/out/savings.json and savings.png.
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


def _run(proto, root: Path, np_ranks: int = 1, **opts):
    from taplab.workflow.runner import Runner, RunOptions

    t0 = time.perf_counter()
    summary = Runner(proto, root, RunOptions(np=np_ranks, progress=False, **opts)).run()
    return summary, time.perf_counter() - t0


def _records(root: Path, first_stage: int = 0) -> dict[str, float]:
    lig = ing = 0.0
    for rec in (root / "stages").glob("*/seg*/record.json"):
        if int(rec.parent.parent.name.split("-")[0]) >= first_stage:
            r = json.loads(rec.read_text())
            lig += r["liggghts_s"]
            ing += r["ingest_s"]
    return {"liggghts_s": lig, "ingest_s": ing}


def bench_quiet(args, work: Path, cache: Path) -> list[dict]:
    import numpy as np
    from bench_dem_knobs import BASE_SCENE, observables, protocol_doc, seed_preparation
    from taplab.workflow import protocol

    base_doc = protocol_doc(copy.deepcopy(BASE_SCENE), args.compact, args.gentle)
    base = protocol.from_dict(base_doc)
    out = {}
    for label, quiet, cap in (("quiet stop (cap 5 ms)", 1e-8, 5e-3),
                              ("fixed 5 ms", 1e-30, 5e-3), ("fixed 20 ms", 1e-30, 20e-3)):
        doc = copy.deepcopy(base_doc)
        doc["scene"]["relaxation"] = {"quiet_ratio": quiet, "max_s": cap}
        proto = protocol.from_dict(doc)
        seed_preparation(proto, base, cache, work, 1)
        root = work / ("quiet-" + label.split()[0] + label.split()[1])
        summary, _wall = _run(proto, root)
        obs = observables(root)
        out[label] = {"t": _records(root, 1)["liggghts_s"], "phi": obs["phi"],
                      "F": float(np.mean(obs["F"])),
                      "steps": float(np.mean([t["steps"] for t in summary["taps"]]))}
    q = out["quiet stop (cap 5 ms)"]
    rows = []
    for label in ("fixed 5 ms", "fixed 20 ms"):
        f = out[label]
        # same beads, same taps: the ratio of DEM steps is the ratio of work, whatever the
        # load of the machine did to the two timings
        rows.append({"saving": f"quiet stop vs {label} (ratio of steps)", "baseline_s": f["t"],
                     "with_saving_s": q["t"], "ratio": f["steps"] / q["steps"],
                     "note": f"steps/tap {f['steps']:.0f} -> {q['steps']:.0f}; "
                             f"phi {f['phi']:.4f} -> {q['phi']:.4f}; "
                             f"F {f['F']:.3f} -> {q['F']:.3f}"})
    return rows


def bench_cache(args, work: Path) -> list[dict]:
    from bench_dem_knobs import BASE_SCENE, protocol_doc
    from taplab.workflow import protocol

    doc_a = protocol_doc(copy.deepcopy(BASE_SCENE), args.compact, 2)
    doc_b = protocol_doc(copy.deepcopy(BASE_SCENE), args.compact, args.gentle)
    a, b = protocol.from_dict(doc_a), protocol.from_dict(doc_b)
    assert a.stage_hash(1) == b.stage_hash(1) and a.run_hash() != b.run_hash()
    old = os.environ.get("TAPLAB_CACHE")
    try:
        os.environ["TAPLAB_CACHE"] = str(work / "cache-shared")
        _run(a, work / "cache-a")
        _s, t_reuse = _run(b, work / "cache-b-reuse")
        os.environ["TAPLAB_CACHE"] = "off"
        _s, t_fresh = _run(b, work / "cache-b-fresh")
    finally:
        if old is None:
            os.environ.pop("TAPLAB_CACHE", None)
        else:
            os.environ["TAPLAB_CACHE"] = old
    return [{"saving": "stage cache: prepare + compact reused", "baseline_s": t_fresh,
             "with_saving_s": t_reuse, "ratio": t_fresh / t_reuse,
             "note": f"protocol with {args.compact} strong + {args.gentle} gentle taps; "
                     "wall time of the whole run"}]


def bench_dumps(args, work: Path, cache: Path) -> list[dict]:
    from bench_dem_knobs import BASE_SCENE, protocol_doc, seed_preparation
    from taplab.workflow import protocol

    doc = protocol_doc(copy.deepcopy(BASE_SCENE), args.compact, args.gentle)
    base = protocol.from_dict(doc)
    res = {}
    for keep in ("all", "last"):
        d = copy.deepcopy(doc)
        d["stages"][2].update(keep_particles=keep, keep_contacts=keep)
        proto = protocol.from_dict(d)
        root = work / f"dumps-{keep}"
        # a cache with the preparation only: the quiet benchmark ran this very protocol, and
        # a gentle stage taken from the cache would have no dumps left to measure
        own = work / f"cache-dumps-{keep}"
        os.environ["TAPLAB_CACHE"] = str(own)
        seed_preparation(proto, base, own, work, 1)
        _run(proto, root, keep_dumps=True)
        os.environ["TAPLAB_CACHE"] = str(cache)
        rec = _records(root, 2)
        size = sum(p.stat().st_size for p in (root / "stages").glob("02-*/seg*/dumps/*"))
        res[keep] = {**rec, "bytes": size}
    a, b = res["all"], res["last"]
    ta, tb = a["liggghts_s"] + a["ingest_s"], b["liggghts_s"] + b["ingest_s"]
    return [{"saving": "dump only kept states (last of the stage) vs every tap",
             "baseline_s": ta, "with_saving_s": tb, "ratio": ta / tb,
             "note": f"gentle stage of {args.gentle} taps: LIGGGHTS {a['liggghts_s']:.1f} -> "
                     f"{b['liggghts_s']:.1f} s, ingest {a['ingest_s']:.2f} -> "
                     f"{b['ingest_s']:.2f} s, dumps {a['bytes'] / 1e6:.2f} -> "
                     f"{b['bytes'] / 1e6:.2f} MB"}]


def bench_overhead(args, work: Path) -> list[dict]:
    from taplab.analysis.pipeline.analyze import analyze_run
    from taplab.workflow import protocol

    proto = protocol.read("default")
    if args.quick:
        proto = protocol.replace_stage(proto, 1, taps=5, target_phi=None)
        proto = protocol.replace_stage(proto, 2, taps=10, restart_every=10)
        proto = protocol.replace_stage(proto, 3, taps=1)
    root = work / "overhead-default"
    summary, wall = _run(proto, root, args.np)
    rec = _records(root)
    t0 = time.perf_counter()
    analyze_run(root, figures=False)
    t_an = time.perf_counter() - t0
    lig = rec["liggghts_s"]
    return [{"saving": "workflow overhead of the default protocol" +
             (" (shortened)" if args.quick else ""),
             "baseline_s": lig, "with_saving_s": wall, "ratio": (wall - lig) / lig,
             "note": f"{summary['n_particles']} beads, {len(summary['taps'])} taps: run wall "
                     f"{wall:.1f} s, LIGGGHTS {lig:.1f} s, overhead {wall - lig:.2f} s "
                     f"({100 * (wall - lig) / lig:.1f}%), of which ingest "
                     f"{rec['ingest_s']:.2f} s; analyze afterwards {t_an:.1f} s"}]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="3 strong, 5 gentle taps; shortened "
                    "default protocol for the overhead")
    ap.add_argument("--only", default="quiet,cache,dumps,overhead",
                    help="comma-separated subset of quiet,cache,dumps,overhead")
    ap.add_argument("--compact", type=int, default=None, help="strong taps (default 6)")
    ap.add_argument("--gentle", type=int, default=None, help="gentle taps (default 10)")
    ap.add_argument("--np", type=int, default=1, help="MPI ranks of the overhead run")
    ap.add_argument("--work", default=None, help="keep run directories here (default: temp)")
    ap.add_argument("--out", default=str(OUT), help="where the JSON and PNG go")
    args = ap.parse_args(argv)
    args.compact = args.compact or (3 if args.quick else 6)
    args.gentle = args.gentle or (5 if args.quick else 10)
    only = args.only.split(",")
    work = Path(args.work) if args.work else Path(tempfile.mkdtemp(prefix="taplab-save-"))
    work.mkdir(parents=True, exist_ok=True)
    cache = work / "cache"
    os.environ["TAPLAB_CACHE"] = str(cache)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    if "quiet" in only:
        rows += bench_quiet(args, work, cache)
    if "cache" in only:
        rows += bench_cache(args, work)
    if "dumps" in only:
        rows += bench_dumps(args, work, cache)
    if "overhead" in only:
        rows += bench_overhead(args, work)
    print(f"{'saving':<58}{'baseline s':>11}{'with s':>9}{'ratio':>8}")
    print("-" * 86)
    for r in rows:
        print(f"{r['saving']:<58}{r['baseline_s']:>11.1f}{r['with_saving_s']:>9.1f}"
              f"{r['ratio']:>8.3f}")
        print(f"    {r['note']}")
    print("ratio = baseline / with saving (overhead row: (wall - LIGGGHTS) / LIGGGHTS)")
    name = "savings_quick" if args.quick else "savings"
    if set(only) != {"quiet", "cache", "dumps", "overhead"} and (out / f"{name}.json").exists():
        # a partial rerun replaces its own rows and keeps the others of the last full run
        mine = {r["saving"] for r in rows}
        old = json.loads((out / f"{name}.json").read_text())["rows"]
        rows = [r for r in old if r["saving"] not in mine] + rows
    with open(out / f"{name}.json", "w") as fh:
        json.dump({"meta": {"quick": args.quick, "compact": args.compact,
                            "gentle": args.gentle, "load_average": os.getloadavg()},
                   "rows": rows}, fh, indent=1)
    _plot(rows, out / f"{name}.png")
    print(f"wrote {out / (name + '.json')} and {out / (name + '.png')}")
    if not args.work:
        shutil.rmtree(work, ignore_errors=True)
    return 0


def _plot(rows: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    labels = [r["saving"] for r in rows]
    vals = [r["ratio"] for r in rows]
    ax.barh(labels, vals, color=["C0" if "overhead" not in lb else "C3" for lb in labels])
    ax.axvline(1.0, color="k", lw=0.8)
    ax.axvline(0.05, color="C3", ls=":", label="5% overhead target")
    ax.set_xscale("log")
    ax.set_xlabel("ratio (time without / with the saving; overhead: extra / LIGGGHTS)")
    ax.tick_params(axis="y", labelsize=7)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)



if __name__ == "__main__":
    sys.exit(main())
