"""Throughput of the dump reader against pandas.read_csv per snapshot, and its cost in a run.

Run:  .venv/bin/python benchmarks/bench_dumps.py [--snapshots 20] [--rows 6000] [--no-liggghts]

1. A pair dump of ``--snapshots`` snapshots of ``--rows`` contacts (rows of the golden pack
   repeated; ~6000 contacts is a 3000-bead pack) is written plain and gzipped to a temporary
   folder and read by
   - ``iter_local`` (taplab.analysis.dumps),
   - the naive way: header lines by Python, each block through ``pandas.read_csv``,
   - the same with ``np.fromstring`` as the block parser,
   - the naiver way: ``pandas.read_csv(path, skiprows=..., nrows=...)`` per snapshot.
   Each is timed best of ``--repeat``; throughput is file MB / s.
2. Unless ``--no-liggghts``: the golden deck tests/data/pack/pack.in is run (one rank) and the
   time to read every dump it wrote is compared with its simulation time.
3. The contact statistics and the yield detection are timed on the golden rest states.

Prints a table and writes benchmarks/out/bench_dumps.png and bench_dumps.json.
"""

from __future__ import annotations

import argparse
import gzip
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
PACK = ROOT / "tests" / "data" / "pack"
OUT = HERE / "out"


def make_dump(path: Path, snapshots: int, rows: int) -> None:
    lines = (PACK / "pairs_0.dump").read_text().splitlines(keepends=True)
    head, body = lines[:9], lines[9:]
    block = "".join((body * (rows // len(body) + 1))[:rows])
    with open(path, "w") as fh:
        for k in range(snapshots):
            h = list(head)
            h[1] = f"{1000 * k}\n"
            h[3] = f"{rows}\n"
            fh.write("".join(h) + block)


def read_taplab(path: Path) -> int:
    from taplab.workflow.dumps import iter_local

    return sum(len(s) for s in iter_local(path))


def read_pandas_blocks(path: Path) -> int:
    import pandas as pd

    opener = gzip.open if path.suffix == ".gz" else open
    total = 0
    with opener(path, "rt") as fh:
        while True:
            line = fh.readline()
            if not line:
                break
            fh.readline()  # timestep
            fh.readline()
            n = int(fh.readline())
            for _ in range(5):
                fh.readline()
            text = "".join(fh.readline() for _ in range(n))
            df = pd.read_csv(io.StringIO(text), sep=" ", header=None)
            total += len(df)
    return total


def read_numpy_blocks(path: Path) -> int:
    """As read_pandas_blocks, with np.fromstring as the block parser."""
    opener = gzip.open if path.suffix == ".gz" else open
    total = 0
    with opener(path, "rt") as fh:
        while fh.readline():
            fh.readline()
            fh.readline()
            n = int(fh.readline())
            for _ in range(5):
                fh.readline()
            text = "".join(fh.readline() for _ in range(n))
            total += np.fromstring(text, sep=" ").reshape(n, -1).shape[0]
    return total


def read_pandas_skiprows(path: Path) -> int:
    """Index the snapshots once, then let pandas seek each block by skiprows/nrows."""
    import pandas as pd

    blocks = []
    with open(path) as fh:
        lineno, n = 0, 0
        for line in fh:
            lineno += 1
            if line.startswith("ITEM: NUMBER"):
                n = int(next(fh))
                lineno += 1
            elif line.startswith("ITEM: ENTRIES"):
                blocks.append((lineno, n))
                for _ in range(n):
                    next(fh)
                lineno += n
    total = 0
    for start, n in blocks:
        total += len(pd.read_csv(path, sep=" ", header=None, skiprows=start, nrows=n))
    return total


def analysis_cost(repeat: int) -> dict:
    """Seconds per rest state (statistics) and per tap (yield detection) on the golden pack."""
    sys.path.insert(0, str(ROOT / "tests"))
    from taplab.analysis.contacts import contact_forces, rest_state_stats
    from taplab.analysis.yields import detect_yields
    from test_yields import MATERIAL, load_state

    states = [load_state(k) for k in range(4)]
    t_stats, t_yield = [], []
    for _ in range(repeat):
        t = time.perf_counter()
        for st in states:
            f = contact_forces(MATERIAL, st.pairs, st.walls,
                               radius_of=dict(zip(st.particle_id.tolist(), st.radius.tolist(),
                                                  strict=True)))
            rest_state_stats(f, (st.pairs["id_i"], st.pairs["id_j"]),
                             st.walls["id_particle"], st.particle_id)
        t_stats.append((time.perf_counter() - t) / len(states))
        t = time.perf_counter()
        for a, b in ((0, 1), (1, 2), (2, 3)):
            detect_yields(states[a], states[b], MATERIAL)
        t_yield.append((time.perf_counter() - t) / 3)
    return {"stats_s_per_state": min(t_stats), "yields_s_per_tap": min(t_yield),
            "particles": len(states[0].particle_id), "contacts": states[0].n_pairs}


def best(fn, path: Path, repeat: int) -> tuple[float, int]:
    times, n = [], 0
    for _ in range(repeat):
        t = time.perf_counter()
        n = fn(path)
        times.append(time.perf_counter() - t)
    return min(times), n


def liggghts_cost(tmp: Path) -> dict | None:
    from taplab.workflow.dumps import iter_custom, iter_local

    exe = shutil.which("liggghts")
    if exe is None:
        return None
    shutil.copy(PACK / "floor.stl", tmp / "floor.stl")
    t = time.perf_counter()
    subprocess.run([exe, "-in", str(PACK / "pack.in"), "-var", "out", str(tmp), "-var", "stl",
                    str(tmp / "floor.stl"), "-log", str(tmp / "log.lammps"), "-screen",
                    "/dev/null"], check=True, timeout=600)
    sim = time.perf_counter() - t
    files = sorted(tmp.glob("*.dump"))
    size = sum(f.stat().st_size for f in files)
    t = time.perf_counter()
    for f in files:
        if f.name.startswith("atoms"):
            list(iter_custom(f))
        else:
            list(iter_local(f, kind="wall" if f.name.startswith("walls") else "pair"))
    parse = time.perf_counter() - t
    return {"simulation_s": sim, "parse_s": parse, "fraction": parse / sim,
            "files": len(files), "mb": size / 1e6}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--snapshots", type=int, default=20)
    ap.add_argument("--rows", type=int, default=6000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-liggghts", action="store_true")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    results = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        plain = tmp / "pairs.dump"
        make_dump(plain, args.snapshots, args.rows)
        gz = tmp / "pairs.dump.gz"
        with open(plain, "rb") as src, gzip.open(gz, "wb", compresslevel=6) as dst:
            shutil.copyfileobj(src, dst)
        mb = plain.stat().st_size / 1e6
        expect = args.snapshots * args.rows
        for label, fn in (("taplab iter_local", read_taplab),
                          ("pandas.read_csv per block", read_pandas_blocks),
                          ("np.fromstring per block", read_numpy_blocks),
                          ("pandas.read_csv skiprows/nrows", read_pandas_skiprows)):
            for kind, path in (("plain", plain), ("gzip", gz)):
                if fn is read_pandas_skiprows and kind == "gzip":
                    continue  # re-decompresses the file for every snapshot: quadratic
                sec, n = best(fn, path, args.repeat)
                assert n == expect, (label, n, expect)
                results.append({"reader": label, "file": kind, "seconds": sec,
                                "mb_per_s": mb / sec, "snapshots_per_s": args.snapshots / sec})
        cost = None
        if not args.no_liggghts:
            (tmp / "deck").mkdir()
            cost = liggghts_cost(tmp / "deck")
    print(f"pair dump: {args.snapshots} snapshots x {args.rows} contacts x 22 columns, "
          f"{mb:.1f} MB plain; best of {args.repeat}; {os.cpu_count()} cores, "
          f"python {sys.version.split()[0]}")
    print(f"{'reader':34s} {'file':6s} {'s':>8s} {'MB/s':>8s} {'snap/s':>8s}")
    for r in results:
        print(f"{r['reader']:34s} {r['file']:6s} {r['seconds']:8.3f} {r['mb_per_s']:8.1f} "
              f"{r['snapshots_per_s']:8.1f}")
    if cost:
        print(f"golden deck: simulation {cost['simulation_s']:.1f} s, reading its "
              f"{cost['files']} dumps ({cost['mb']:.2f} MB) {cost['parse_s']:.3f} s = "
              f"{100 * cost['fraction']:.2f} % of the simulation time")
    ana = analysis_cost(args.repeat)
    print(f"analysis of the golden pack ({ana['particles']} beads, {ana['contacts']} pair "
          f"contacts): statistics {1e3 * ana['stats_s_per_state']:.1f} ms per rest state, "
          f"yield detection {1e3 * ana['yields_s_per_tap']:.1f} ms per tap")
    # a 3000-bead run (docs: 4.8 s per 1e4 steps on one rank, 1.5 MB per pair snapshot):
    # one kept rest state per tap of >= 1e4 steps
    rate = next(r["mb_per_s"] for r in results if r["reader"].startswith("taplab")
                and r["file"] == "plain")
    est = 1.5 / rate / 4.8
    print(f"3000 beads, one 1.5 MB pair snapshot per 1e4-step tap (4.8 s): parse "
          f"{1.5 / rate:.3f} s = {100 * est:.2f} % of the simulation time")
    with open(OUT / "bench_dumps.json", "w") as fh:
        json.dump({"results": results, "liggghts": cost, "analysis": ana, "mb": mb,
                   "snapshots": args.snapshots, "rows": args.rows,
                   "estimate_fraction_3000_beads": est}, fh, indent=2)
    _plot(results)
    return 0


def _plot(results) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    labels = [f"{r['reader']}\n({r['file']})" for r in results]
    ax.barh(np.arange(len(results)), [r["mb_per_s"] for r in results], color="C0")
    ax.set_yticks(np.arange(len(results)), labels, fontsize=7)
    ax.set_xscale("log")
    ax.set_xlabel("throughput [MB/s of plain-text dump]")
    ax.set_title("reading LIGGGHTS pair dumps")
    fig.tight_layout()
    fig.savefig(OUT / "bench_dumps.png", dpi=110)


if __name__ == "__main__":
    sys.exit(main())
