"""The paper's Fig. 3 from the DEM: a shipped sweep over compaction, run, analysed and fitted.

Run:  .venv/bin/python benchmarks/bench_fig3.py [--protocol fig3-window] [--jobs 3]
                                                 [--out benchmarks/out/fig3]

The default, ``fig3-window``, is three runs of the 238-bead reference window (0, 20 and 120
strong taps, then 150 gentle taps each at 100 MPa), 7.8e9 particle-steps in all (measured,
docs/results.md): run its members side by side (``--jobs 3``; more jobs than cores are
allowed here, the members are independent). ``--protocol fig3-aging --np 2`` is the
1000-bead scene, ~3.5e10. A run directory that is already complete is not recomputed
(taplab's run directories resume), so rerunning this script on the same ``--out`` only redoes
``analyze`` and ``fit`` and prints the table again; ``--collect`` only fits and tables.

Prints one row per packing fraction: phi_s (the fit's gauge, then by the top surface and
by the centre of mass), the change of phi_com over the gentle taps, tau at
t_w = 10 and 100, beta and alpha with their 95 % intervals, how many tau lie beyond the
longest lag (extrapolated), the yield fraction of the first and last gentle tap, the trap
model's x, and each run's particle-steps and wall time. Writes benchmarks/out/fig3.json and
copies the sweep's figures (fit_tau_tw.png, fit_exponents.png, fit_compaction.png) beside it
as fig3_*.png.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import time
from pathlib import Path

from taplab.analysis.pipeline.analyze import AnalyzeOptions, analyze_sweep
from taplab.analysis.pipeline.fit_sweep import describe_sweep, fit_sweep
from taplab.analysis.pipeline.numtext import interval
from taplab.workflow.errors import TaplabError
from taplab.workflow.runner import RunOptions, run_file

sys.path.insert(0, str(Path(__file__).parent))
from table_aging import phi_start

OUT = Path(__file__).resolve().parent / "out"


def _member_row(member: dict, out: Path) -> dict:
    run = out / member["label"]
    summary = json.loads((run / "summary.json").read_text())
    gentle = [t for t in summary["taps"] if t["stage"] == "gentle"]
    F = [t["sliding_fraction"] for t in gentle if t.get("sliding_fraction") is not None]
    n_taps = len(summary["taps"])
    steps = sum(t["steps"] for t in summary["taps"])
    fit = json.loads((run / "fit.json").read_text()) if (run / "fit.json").is_file() else None
    start = phi_start(summary, fit, gentle[0]["index"]) if gentle else {}
    return {
        **member,
        "phi_bulk_end": gentle[-1]["phi_bulk"] if gentle else None,
        # phi_s by the camera's gauge and by the centre of mass; phi_com's change is the one
        # a window of a few hundred beads resolves (docs/results.md, the bulk box held fixed)
        "phi_surface_start": start.get("phi_surface"), "phi_com_start": start.get("phi_com"),
        "dphi_com_gentle": (gentle[-1]["phi_com"] - start["phi_com"]
                            if gentle and start.get("phi_com") is not None else None),
        "F_first": F[0] if F else None, "F_last": F[-1] if F else None,
        "wall_time_s": summary["wall_time_s"], "n_taps": n_taps,
        "s_per_tap": summary["wall_time_s"] / max(n_taps, 1),
        "particle_steps": summary["n_particles"] * steps,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--np", type=int, default=1, help="MPI ranks per run")
    ap.add_argument("--jobs", type=int, default=3, help="members run side by side")
    ap.add_argument("--out", type=Path, default=OUT / "fig3", help="the sweep's directory")
    ap.add_argument("--protocol", default="fig3-window", help="a protocol with a sweep")
    ap.add_argument("--collect", action="store_true", help="run and analyse nothing: fit "
                    "and table a sweep whose members `taplab analyze` has done")
    args = ap.parse_args(argv)

    t0 = time.perf_counter()
    # what `taplab run`, `taplab analyze --no-figures` and `taplab fit` do on the sweep
    try:
        if not args.collect:
            run_file(args.protocol, args.out, RunOptions(np=args.np, progress=False),
                     jobs=args.jobs, force_jobs=True)
            analyze_sweep(args.out, AnalyzeOptions(figures=False))
        fit = fit_sweep(args.out)
    except TaplabError as exc:
        print(f"bench_fig3: {exc}", file=sys.stderr)
        return exc.exit_code
    print("\n".join(describe_sweep(fit)))
    rows = [_member_row(m, args.out) for m in fit["members"]]

    head = ("run", "phi_s", "phi_surface", "phi_com", "dphi_com gentle", "tau(10)",
            "tau(100)", "beta", "alpha", "tau > lag", "F first->last", "trap x",
            "particle-steps", "wall s")
    print(" | ".join(head))
    for r in rows:
        tau = r["tau_at_tw"]
        fmt = [r["label"], f"{r['phi_s']:.4f}",
               *(f"{r[k]:.4f}" if r[k] is not None else "n/a"
                 for k in ("phi_surface_start", "phi_com_start")),
               f"{r['dphi_com_gentle']:+.1e}" if r["dphi_com_gentle"] is not None else "n/a",
               *(f"{tau[k]:.0f}" if tau[k] else "n/a" for k in ("10", "100")),
               interval(r["beta"], r["beta_ci95"]),
               interval(r["alpha"], r["alpha_ci95"]),
               f"{r['n_tau_beyond_longest_lag']}/{r['n_tau']}",
               f"{r['F_first']:.2f}->{r['F_last']:.2f}" if r["F_first"] else "n/a",
               interval(r["dsigma_over_sigma0"], r["dsigma_over_sigma0_ci95"]),
               f"{r['particle_steps']:.2e}", f"{r['wall_time_s']:.0f}"]
        print(" | ".join(fmt))
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / "fig3.json").write_text(json.dumps(
        {"protocol": args.protocol, "np": args.np, "out": str(args.out), "rows": rows,
         "this_invocation_s": time.perf_counter() - t0}, indent=1))
    for name in ("fit_tau_tw.png", "fit_exponents.png", "fit_compaction.png"):
        src = args.out / "figures" / name
        if src.is_file():
            shutil.copyfile(src, OUT / f"fig3_{name.removeprefix('fit_')}")
    print(f"-> {OUT / 'fig3.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
