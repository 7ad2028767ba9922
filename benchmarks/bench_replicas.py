"""Replicas or MPI? Two packs side by side against two in a row and against one on two ranks.

Run:  .venv/bin/python benchmarks/bench_replicas.py [--window 6] [--taps 2] [--rounds 2]

One small protocol (a ``--window`` x ``--window`` x ``--window`` bead-diameter pile, the
default scene otherwise, ``--taps`` gentle taps with every state kept, one LIGGGHTS process
for the whole gentle stage) is run three ways, each a fresh ``taplab run`` in a subprocess:

  A  replicas=2 jobs=2   two packs at once, one rank each (two cores)
  B  replicas=2 jobs=1   the same two packs one after the other (one core)
  C  np=2                one pack (replica 1's) on two MPI ranks (two cores)

The prepared packs are made once (an untimed warm-up) and given to every timed run through a
stage cache holding the preparations only, so every timed run computes exactly the gentle
stage. The configurations run interleaved (A B C A B C ...) and the best of ``--rounds`` is
kept for each: on a shared machine the load drifts, and only neighbouring runs compare.

Throughput is counted in particle-steps (beads x DEM steps of the tap stages, from each
tap's ``steps`` in summary.json) per second per core, two ways:

  wall       particle-steps / (wall time of the taplab command x cores it occupies)
  liggghts   particle-steps / (sum over LIGGGHTS processes of their segments' ``liggghts_s``
             x ranks per process): LIGGGHTS alone, without Python start-up and ingest
  total      particle-steps / wall time: what the whole command delivers (on a loaded
             machine a process does not get a whole core, and this is what one waits for)

The load average is recorded before and after every run. Writes benchmarks/out/replicas.json.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "out"

CONFIGS: dict[str, dict] = {
    "A": {"label": "--replicas 2 --jobs 2 (np 1 each)",
          "args": ["--replicas", "2", "--jobs", "2"], "cores": 2, "ranks": 1},
    "B": {"label": "--replicas 2 --jobs 1 (one after the other)",
          "args": ["--replicas", "2", "--jobs", "1"], "cores": 1, "ranks": 1},
    "C": {"label": "one replica on --np 2",
          "args": ["--np", "2"], "cores": 2, "ranks": 2},
}


def protocol_toml(window: float, taps: int) -> str:
    """The benchmark's protocol: a small pile, the default scene, one gentle segment."""
    return f"""\
name = "bench-replicas"
[scene.cell]
window_x_diameters = {window}
window_y_diameters = {window}
fill_height_diameters = {window}
[[stages]]
kind = "prepare"
[[stages]]
kind = "gentle"
taps = {taps}
restart_every = {taps}
"""


def taplab(args: list[str], cache: Path, log: Path) -> float:
    """Run ``taplab ARGS`` with its own stage cache; returns the wall time [s]."""
    env = {**os.environ, "TAPLAB_CACHE": str(cache), "OMP_NUM_THREADS": "1",
           "OPENBLAS_NUM_THREADS": "1", "OMPI_ALLOW_RUN_AS_ROOT": "1",
           "OMPI_ALLOW_RUN_AS_ROOT_CONFIRM": "1"}
    t0 = time.perf_counter()
    with open(log, "w") as fh:
        proc = subprocess.run([sys.executable, "-m", "taplab.workflow.cli", "run", *args,
                               "--quiet"], env=env, stdout=fh, stderr=subprocess.STDOUT)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"taplab {' '.join(args)} failed (exit {proc.returncode}); see {log}")
    return wall


def prepare_only_cache(proto_path: Path, warm_cache: Path, target: Path) -> None:
    """A stage cache holding the two packs' preparations and nothing else (hard links)."""
    from taplab.workflow import protocol, replicas, stagecache

    proto = protocol.read(str(proto_path))
    keys = {f"{p.stage_hash(0)}-{stagecache.code_key()}" for _, p in replicas.members(proto, 2)}
    target.mkdir(parents=True)
    for entry in warm_cache.iterdir():
        if entry.name in keys:
            shutil.copytree(entry, target / entry.name, copy_function=os.link)
    have = {p.name for p in target.iterdir()}
    if have != keys:
        raise SystemExit(f"warm-up did not cache both preparations: {sorted(keys - have)}")


def measure(out: Path) -> dict:
    """Particle-steps and LIGGGHTS seconds of the tap stages of every run under ``out``."""
    runs = sorted(p.parent for p in out.rglob("summary.json"))
    ps, lig, procs = 0, 0.0, 0
    for run in runs:
        s = json.loads((run / "summary.json").read_text())
        if s.get("status") != "complete":
            raise SystemExit(f"{run} is not complete")
        ps += s["n_particles"] * sum(t["steps"] for t in s["taps"])
        for rec in sorted(run.glob("stages/*/seg*/record.json")):
            if "prepare" in rec.parent.parent.name:
                continue  # from the cache: not computed by this run
            lig += json.loads(rec.read_text())["liggghts_s"]
            procs += 1
    n = [json.loads((r / "summary.json").read_text())["n_particles"] for r in runs]
    return {"runs": len(runs), "n_particles": n, "particle_steps": ps, "liggghts_s": lig,
            "liggghts_processes": procs}


def summarise(rows: list[dict]) -> dict:
    """Best of the rounds per configuration, their ratios, and the load seen.

    ``total`` is the particle-steps per second of the whole command (all its cores): on a
    loaded machine a process does not get a whole core, so "per core" divides by cores
    occupied, not cores obtained, and the total is what a user waits for.
    """
    best = {}
    for name, cfg in CONFIGS.items():
        mine = [r for r in rows if r["config"] == name]
        if not mine:
            continue
        best[name] = {"label": cfg["label"],
                      "wall_per_core": max(r["wall_per_core"] for r in mine),
                      "liggghts_per_core": max(r["liggghts_per_core"] for r in mine),
                      "total": max(r["particle_steps"] / r["wall_s"] for r in mine),
                      "wall_s": min(r["wall_s"] for r in mine)}
    ratios = {f"{a}/{b}": {k: best[a][k] / best[b][k]
                           for k in ("wall_per_core", "liggghts_per_core", "total")}
              for a, b in (("A", "B"), ("A", "C"), ("B", "C")) if a in best and b in best}
    loads = [x for r in rows for x in (r["load_before"][0], r["load_after"][0])]
    return {"load_average_1min": {"min": min(loads), "max": max(loads)}, "best": best,
            "ratios": ratios}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=float, default=6.0, help="pile size [bead diameters]")
    ap.add_argument("--taps", type=int, default=2, help="gentle taps per run")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds (best kept)")
    ap.add_argument("--work", type=Path, default=None, help="run directories (default: temp)")
    ap.add_argument("--out", type=Path, default=OUT / "replicas.json")
    ap.add_argument("--resummarise", action="store_true",
                    help="recompute the summary of the rows already in --out; run nothing")
    args = ap.parse_args(argv)
    if args.resummarise:
        doc = json.loads(args.out.read_text())
        doc.update(summarise(doc["rows"]))
        args.out.write_text(json.dumps(doc, indent=2) + "\n")
        print(json.dumps({k: doc[k] for k in ("best", "ratios", "load_average_1min")},
                         indent=1))
        return 0
    work = args.work or Path(tempfile.mkdtemp(prefix="taplab-replicas-"))
    work.mkdir(parents=True, exist_ok=True)
    proto = work / "bench-replicas.toml"
    proto.write_text(protocol_toml(args.window, args.taps))

    print(f"warm-up (untimed): preparing both packs into {work / 'cache-warm'}", flush=True)
    if not (work / "warm" / "replica=2" / "summary.json").is_file():
        taplab([str(proto), "--out", str(work / "warm"), *CONFIGS["A"]["args"]],
               work / "cache-warm", work / "warm.log")
    rows = []
    for r in range(1, args.rounds + 1):
        for name, cfg in CONFIGS.items():
            tag = f"r{r}-{name}"
            cache = work / f"cache-{tag}"
            out = work / tag
            for old in (cache, out):
                if old.exists():
                    shutil.rmtree(old)
            prepare_only_cache(proto, work / "cache-warm", cache)
            load0 = os.getloadavg()
            wall = taplab([str(proto), "--out", str(out), *cfg["args"]], cache,
                          work / f"{tag}.log")
            load1 = os.getloadavg()
            m = measure(out)
            row = {"round": r, "config": name, "label": cfg["label"], "wall_s": wall,
                   "cores": cfg["cores"], "ranks_per_process": cfg["ranks"], **m,
                   "load_before": list(load0), "load_after": list(load1)}
            row["wall_per_core"] = m["particle_steps"] / (wall * cfg["cores"])
            row["liggghts_per_core"] = m["particle_steps"] / (m["liggghts_s"] * cfg["ranks"])
            rows.append(row)
            print(f"round {r} {name} ({cfg['label']}): {m['particle_steps']:.3g} "
                  f"particle-steps in {wall:.1f} s wall, LIGGGHTS {m['liggghts_s']:.1f} s; "
                  f"{row['wall_per_core']:.3g} /s/core (wall), "
                  f"{row['liggghts_per_core']:.3g} /s/core (LIGGGHTS); load "
                  f"{load0[0]:.2f} -> {load1[0]:.2f}", flush=True)
    doc = {"command": "python benchmarks/bench_replicas.py " + " ".join(
               f"--{k} {v}" for k, v in (("window", args.window), ("taps", args.taps),
                                          ("rounds", args.rounds))),
           "machine": {"cores": os.cpu_count(), "processor": platform.processor() or
                       platform.machine(), "python": platform.python_version()},
           "window_d": args.window, "gentle_taps": args.taps, "rounds": args.rounds,
           **summarise(rows), "rows": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(doc, indent=2) + "\n")
    print(json.dumps({k: doc[k] for k in ("best", "ratios", "load_average_1min")}, indent=1))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
