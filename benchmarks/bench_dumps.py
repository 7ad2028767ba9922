"""Throughput and memory of the dump reader against plain pandas, and its cost in a run.

Run:  .venv/bin/python benchmarks/bench_dumps.py [--mb 50] [--rows 6000] [--repeat 5]
                                                 [--no-liggghts] [--no-gzip]

1. A pair dump of about ``--mb`` MB (snapshots of ``--rows`` contacts: the rows of the golden
   pack repeated with ids offset per copy, so every pair is unique; ~6000 contacts is a
   3000-bead pack) is written plain and gzipped to a temporary folder and read by
   - ``iter_local`` (taplab.workflow.dumps), with its data checks and without,
   - plain pandas: header lines by Python, each block through ``pandas.read_csv``,
   - the same with ``np.fromstring`` as the block parser,
   - ``pandas.read_csv(path, skiprows=..., nrows=...)`` per snapshot.
   Each is timed (CPU time of the process, and the wall clock) best of ``--repeat``, the
   readers taking turns, in this one run; the table gives MB/s and the ratio of each time to
   plain pandas' ("as fast as pandas": near 1).
2. Memory: a child process reads the whole dump with ``iter_local`` and reports its peak
   resident memory, and so does one that reads only its first two snapshots; memory bounded
   by one snapshot means the two peaks differ by about a snapshot, not by the file.
3. ``taplab contacts`` (the Survey: radii from the contact network, data checks, statistics)
   per snapshot of the same dump.
4. Unless ``--no-liggghts``: the golden deck tests/data/pack/pack.in is run (one rank) and the
   time to read every dump it wrote is compared with its simulation time.
5. The contact statistics and the yield detection are timed on the golden rest states.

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


def make_dump(path: Path, rows: int, mb: float) -> int:
    """Write snapshots of ``rows`` unique contacts until the file holds ``mb`` MB; return
    the number of snapshots."""
    lines = (PACK / "pairs_0.dump").read_text().splitlines(keepends=True)
    head, body = lines[:9], lines[9:]
    block = []
    for k in range(rows):
        parts = body[k % len(body)].split()
        copy = k // len(body)
        parts[6] = str(int(parts[6]) + 1000 * copy)  # id_i, id_j of copy k: a new pair
        parts[7] = str(int(parts[7]) + 1000 * copy)
        block.append(" ".join(parts) + " \n")
    text = "".join(block)
    snapshots = 0
    with open(path, "w") as fh:
        while fh.tell() < mb * 1e6:
            h = list(head)
            h[1] = f"{1000 * snapshots}\n"
            h[3] = f"{rows}\n"
            fh.write("".join(h) + text)
            snapshots += 1
    return snapshots


def read_taplab(path: Path) -> int:
    from taplab.workflow.dumps import iter_local

    return sum(len(s) for s in iter_local(path))


def read_taplab_unchecked(path: Path) -> int:
    from taplab.workflow.dumps import iter_local

    return sum(len(s) for s in iter_local(path, check=False))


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


_CHILD = """
import resource, sys, itertools
from taplab.workflow.dumps import iter_local
n = int(sys.argv[2])
rows = sum(len(s) for s in itertools.islice(iter_local(sys.argv[1]), n if n > 0 else None))
print(rows, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def peak_memory(path: Path, snapshots: int) -> tuple[int, float]:
    """Rows read and peak resident memory (MB) of a child reading ``snapshots`` (0: all)."""
    out = subprocess.run([sys.executable, "-c", _CHILD, str(path), str(snapshots)],
                         capture_output=True, text=True, check=True,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    rows, kb = out.stdout.split()
    return int(rows), int(kb) / 1024


def survey_cost(path: Path, snapshots: int) -> float:
    """Seconds per snapshot of taplab contacts (no atoms: R* from the contact network)."""
    from taplab.analysis.contacts import Material
    from taplab.analysis.pipeline.contact_survey import Survey, SurveyOptions

    opts = SurveyOptions(Material(1e8, 0.25, 0.5))
    t = time.perf_counter()
    n = 0
    for _ in zip(range(snapshots), Survey([str(path)], opts), strict=False):
        n += 1
    return (time.perf_counter() - t) / n


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mb", type=float, default=50.0, help="size of the plain dump, MB")
    ap.add_argument("--rows", type=int, default=6000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-liggghts", action="store_true")
    ap.add_argument("--no-gzip", action="store_true")
    args = ap.parse_args(argv)
    OUT.mkdir(parents=True, exist_ok=True)
    results = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        plain = tmp / "pairs.dump"
        snapshots = make_dump(plain, args.rows, args.mb)
        files = [("plain", plain)]
        if not args.no_gzip:
            gz = tmp / "pairs.dump.gz"
            with open(plain, "rb") as src, gzip.open(gz, "wb", compresslevel=6) as dst:
                shutil.copyfileobj(src, dst)
            files.append(("gzip", gz))
        mb = plain.stat().st_size / 1e6
        expect = snapshots * args.rows
        for fn in (read_taplab, read_pandas_blocks, read_numpy_blocks):
            fn(PACK / "pairs_0.dump")  # imports and first calls outside the timing
        readers = [(label, fn, kind, path) for label, fn in (
            ("taplab iter_local", read_taplab),
            ("taplab iter_local, check=False", read_taplab_unchecked),
            ("pandas.read_csv per block", read_pandas_blocks),
            ("np.fromstring per block", read_numpy_blocks),
            ("pandas.read_csv skiprows/nrows", read_pandas_skiprows)) for kind, path in files
            # skiprows on gzip re-decompresses the file for every snapshot: quadratic
            if not (fn is read_pandas_skiprows and kind == "gzip")]
        # round robin, best of --repeat: the machine's load drifts, so each reader sees the
        # same drift, and the ratios to pandas come from the same minutes
        # CPU time of this process (each reader is single-threaded), so that other jobs on
        # the machine weigh less than on the wall clock, which is kept beside it
        times: dict[tuple[str, str], list[tuple[float, float]]] = {}
        for _ in range(args.repeat):
            for label, fn, kind, path in readers:
                t, w = time.process_time(), time.perf_counter()
                n = fn(path)
                times.setdefault((label, kind), []).append(
                    (time.process_time() - t, time.perf_counter() - w))
                assert n == expect, (label, n, expect)
        for (label, kind), ts in times.items():
            sec = min(c for c, _ in ts)
            results.append({"reader": label, "file": kind, "seconds": sec,
                            "wall_seconds": min(w for _, w in ts),
                            "mb_per_s": mb / sec, "snapshots_per_s": snapshots / sec})
        for r in results:
            ref = next(x for x in results if x["reader"] == "pandas.read_csv per block"
                       and x["file"] == r["file"])
            r["ratio_to_pandas"] = r["seconds"] / ref["seconds"]
            r["wall_ratio_to_pandas"] = r["wall_seconds"] / ref["wall_seconds"]
        rows_all, peak_all = peak_memory(plain, 0)
        rows_two, peak_two = peak_memory(plain, 2)
        assert rows_all == expect and rows_two == 2 * args.rows
        memory = {"peak_rss_mb_whole_file": peak_all, "peak_rss_mb_two_snapshots": peak_two,
                  "snapshot_mb": mb / snapshots, "file_mb": mb}
        survey = survey_cost(plain, min(snapshots, 5))
        cost = None
        if not args.no_liggghts:
            (tmp / "deck").mkdir()
            cost = liggghts_cost(tmp / "deck")
    print(f"pair dump: {snapshots} snapshots x {args.rows} contacts x 22 columns, "
          f"{mb:.1f} MB plain; best of {args.repeat}; {os.cpu_count()} cores, "
          f"python {sys.version.split()[0]}")
    print("CPU seconds of the reading process, best of the runs; MB/s and the ratio to plain "
          "pandas from them; the wall clock's ratio last")
    print(f"{'reader':34s} {'file':6s} {'cpu s':>8s} {'MB/s':>8s} {'snap/s':>8s} {'/pandas':>8s}"
          f" {'wall':>8s}")
    for r in results:
        print(f"{r['reader']:34s} {r['file']:6s} {r['seconds']:8.3f} {r['mb_per_s']:8.1f} "
              f"{r['snapshots_per_s']:8.1f} {r['ratio_to_pandas']:8.2f} "
              f"{r['wall_ratio_to_pandas']:8.2f}")
    print(f"memory: peak RSS reading the whole {mb:.0f} MB file {peak_all:.0f} MB, reading its "
          f"first 2 snapshots {peak_two:.0f} MB (one snapshot is {mb / snapshots:.1f} MB of text)")
    print(f"taplab contacts (R* from the contact network, checks, statistics): "
          f"{survey:.3f} s per {args.rows}-contact snapshot")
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
    rate = next(r["mb_per_s"] for r in results if r["reader"] == "taplab iter_local"
                and r["file"] == "plain")
    est = 1.5 / rate / 4.8
    print(f"3000 beads, one 1.5 MB pair snapshot per 1e4-step tap (4.8 s): parse "
          f"{1.5 / rate:.3f} s = {100 * est:.2f} % of the simulation time")
    with open(OUT / "bench_dumps.json", "w") as fh:
        json.dump({"results": results, "memory": memory, "survey_s_per_snapshot": survey,
                   "liggghts": cost, "analysis": ana, "mb": mb, "snapshots": snapshots,
                   "rows": args.rows, "estimate_fraction_3000_beads": est}, fh, indent=2)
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
