"""Trap model: accuracy, run time against error for every method, and stress.

Run ``.venv/bin/python benchmarks/bench_trap_model.py`` (about two minutes). Prints three
tables and writes ``benchmarks/out/trap_model_bench.png`` and ``trap_model_bench.json``.

1. Convergence: max relative error of F over t = 1..1e6 against an over-resolved reference,
   per nodes-per-panel, for dsigma/sigma0 = 0.01..5 and both clocks.
2. Run time against error (dsigma = sigma0/20): the spectral solver (single level, and the
   public ``solve`` with its two levels and error estimate), the general path (forms given as
   functions), and the naive baseline, the density on a (sigma_n, sigma_t) grid stepped tap by
   tap (taps map) or by explicit Euler. The baseline cannot reach t = 1e6 in reasonable time:
   it runs to 1e3 taps and its cost, constant per tap, is extrapolated to 1e6 (marked).
3. Stress: dsigma/sigma0 = 1e-3..1e2, t up to 1e9, coarse quadratures.

BLAS threads are pinned to one (``OPENBLAS_NUM_THREADS=1`` unless set): on a shared two-core
machine OpenBLAS threads make the small eigen-decompositions 10-100 times slower.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import json
import time
import warnings
from pathlib import Path

import numpy as np
from taplab.analysis.trap import forms as trap_forms
from taplab.analysis.trap import inputs as trap_inputs
from taplab.analysis.trap import reference as trap_reference
from taplab.analysis.trap import spectral as trap_spectral
from taplab.analysis.trap.model import AccuracyWarning, TrapModel

OUT = Path(__file__).parent / "out"
T = np.unique(np.round(np.logspace(0, 6, 61)))


def best_time(fn, repeat: int = 5) -> float:
    """Minimum wall time of ``repeat`` calls (the least perturbed by other load)."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def single_level(x: float, t: np.ndarray, clock: str, nodes: int, panel: float) -> np.ndarray:
    meas = trap_inputs.paper_measures(x, 1.0, 1.0, float(np.max(t)), nodes, panel)
    spec = trap_spectral.spectrum(meas.omega_p, meas.p)
    return trap_spectral.yield_from_injection(spec, t, clock)


def reference(x: float, t: np.ndarray, clock: str) -> np.ndarray:
    return single_level(x, t, clock, 24, 0.7)


def rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a / b - 1.0)))


def convergence() -> list[dict]:
    rows = []
    print("\n1. Convergence: max |F/F_ref - 1| over t = 1..1e6 (panel = 2 min(dsigma, sigma0))")
    print(f"{'x':>6} {'clock':>11} " + " ".join(f"{f'n={n}':>9}" for n in (4, 6, 8, 10, 12)))
    for x in (0.01, 0.05, 0.2, 1.0, 5.0):
        for clock in ("continuous", "taps"):
            ref = reference(x, T, clock)
            errs = [rel_err(single_level(x, T, clock, n, 2.0), ref) for n in (4, 6, 8, 10, 12)]
            rows.append({"x": x, "clock": clock, "nodes": [4, 6, 8, 10, 12], "error": errs})
            print(f"{x:6g} {clock:>11} " + " ".join(f"{e:9.1e}" for e in errs))
    return rows


def speed() -> list[dict]:
    x, rows = 0.05, []
    print("\n2. Run time against error, dsigma = sigma0/20 (times: best of 5)")
    print(f"{'method':>34} {'setting':>16} {'t_max':>7} {'time [s]':>10} "
          f"{'time to 1e6 [s]':>16} {'max rel err':>12}")

    def show(method, setting, t_max, secs, secs_1e6, err, extrapolated=False):
        mark = " (extrap.)" if extrapolated else ""
        print(f"{method:>34} {setting:>16} {t_max:7.0e} {secs:10.4f} {secs_1e6:12.4g}{mark:>4} "
              f"{err:12.1e}")
        rows.append({"method": method, "setting": setting, "t_max": t_max, "time_s": secs,
                     "time_to_1e6_s": secs_1e6, "error": err, "extrapolated": extrapolated})

    for clock in ("continuous", "taps"):
        ref = reference(x, T, clock)
        for n in (4, 6, 8, 10):
            secs = best_time(lambda n=n, clock=clock: single_level(x, T, clock, n, 2.0))
            show(f"spectral, one level ({clock})", f"nodes={n}", 1e6, secs, secs,
                 rel_err(single_level(x, T, clock, n, 2.0), ref))

        def public(clock=clock):
            return TrapModel(x).solve(T, clock)

        secs = best_time(public)
        show(f"TrapModel.solve + estimate ({clock})", "nodes=8", 1e6, secs, secs,
             rel_err(public().F, ref))
    ref_c = reference(x, T, "continuous")

    def general():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AccuracyWarning)
            return TrapModel(x, omega=lambda a, b: trap_forms.omega_paper(a, b, x),
                             p_rej=trap_forms.p_rej_paper).solve(T)

    secs = best_time(general, 2)
    show("general path, forms as functions", "nodes=8", 1e6, secs, secs,
         rel_err(general().F, ref_c))

    # the naive baseline: the grid density stepped in time from P_rej
    t_bf = np.arange(0, 1001, 50)
    for clock in ("taps", "continuous"):
        exact = reference(x, t_bf[1:], clock)
        for n in (25, 50, 100, 200):
            cells = trap_reference.grid_cells(x, n_sigma_n=n, n_q=2 * n)
            secs = best_time(lambda cells=cells, clock=clock:
                             trap_reference.brute_force(cells, t_bf, clock), 2)
            err = rel_err(trap_reference.brute_force(cells, t_bf, clock)[1:], exact)
            name = "grid, taps map" if clock == "taps" else "grid, explicit Euler dt=1"
            show(name, f"{n}x{2 * n} cells", 1e3, secs, secs * 1e3, err, extrapolated=True)
    return rows


def speedup(rows: list[dict]) -> dict:
    """Brute force's best error and the spectral time at the same or better error."""
    out = {}
    for clock, base in (("taps", "grid, taps map"), ("continuous", "grid, explicit Euler dt=1")):
        bf = [r for r in rows if r["method"] == base]
        best = min(bf, key=lambda r: r["error"])
        sp = [r for r in rows if r["method"] == f"spectral, one level ({clock})"
              and r["error"] <= best["error"]]
        fastest = min(sp, key=lambda r: r["time_to_1e6_s"])
        out[clock] = {"brute_force_error": best["error"],
                      "brute_force_time_to_1e6_s": best["time_to_1e6_s"],
                      "spectral_setting": fastest["setting"], "spectral_error": fastest["error"],
                      "spectral_time_s": fastest["time_to_1e6_s"],
                      "speedup": best["time_to_1e6_s"] / fastest["time_to_1e6_s"]}
        print(f"   {clock}: brute force best error {best['error']:.1e} would take "
              f"{best['time_to_1e6_s']:.0f} s to t = 1e6; spectral ({fastest['setting']}) gets "
              f"{fastest['error']:.1e} in {fastest['time_to_1e6_s'] * 1e3:.2f} ms: "
              f"{out[clock]['speedup']:.1e} times faster")
    return out


def stress() -> list[dict]:
    rows = []
    t = np.unique(np.round(np.logspace(0, 9, 37)))
    print("\n3. Stress: t = 1..1e9")
    print(f"{'x':>7} {'clock':>11} {'nodes':>5} {'finite':>6} {'min F':>10} "
          f"{'mass defect':>11} {'err. est.':>9} {'warned':>6} {'time [s]':>8}")
    for x in (1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0):
        for clock in ("continuous", "taps"):
            for nodes in (2, 4, 8):
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always", AccuracyWarning)
                    t0 = time.perf_counter()
                    sol = TrapModel(x, nodes=nodes).solve(t, clock)
                    secs = time.perf_counter() - t0
                    defect = float(np.max(np.abs(sol.mass(t[::4]) - 1.0)))
                warned = any(issubclass(w.category, AccuracyWarning) for w in caught)
                row = {"x": x, "clock": clock, "nodes": nodes,
                       "finite": bool(np.all(np.isfinite(sol.F))), "min_F": float(sol.F.min()),
                       "mass_defect": defect, "error_estimate": float(sol.error_estimate.max()),
                       "warned": warned, "time_s": secs}
                rows.append(row)
                print(f"{x:7g} {clock:>11} {nodes:5d} {row['finite']!s:>6} {row['min_F']:10.2e} "
                      f"{defect:11.1e} {row['error_estimate']:9.1e} {warned!s:>6} {secs:8.3f}")
    return rows


def plot(conv: list[dict], rows: list[dict]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_c, ax_s) = plt.subplots(1, 2, figsize=(12, 4.8))
    for r in conv:
        ls = "-" if r["clock"] == "continuous" else "--"
        ax_c.semilogy(r["nodes"], np.maximum(r["error"], 1e-16), ls, marker="o",
                      label=f"x = {r['x']:g} ({r['clock']})")
    ax_c.axhline(1e-6, color="k", ls=":", label="target 1e-6")
    ax_c.set_xlabel("Gauss nodes per panel [1]")
    ax_c.set_ylabel("max relative error of F, t = 1..1e6 [1]")
    ax_c.set_title("convergence of the spectral solver")
    ax_c.legend(fontsize=7, ncol=2)
    methods = sorted({r["method"] for r in rows})
    for i, m in enumerate(methods):
        sel = [r for r in rows if r["method"] == m]
        ax_s.loglog([r["time_to_1e6_s"] for r in sel], [r["error"] for r in sel],
                    marker="os^vD<>p"[i % 8], ls="-", label=m + (" (extrapolated to 1e6)"
                                                               if sel[0]["extrapolated"] else ""))
    ax_s.axhline(1e-6, color="k", ls=":")
    ax_s.axvline(0.1, color="k", ls=":")
    ax_s.set_xlabel("run time for the F(t) curve t = 1..1e6 [s]")
    ax_s.set_ylabel("max relative error of F [1]")
    ax_s.set_title(r"run time against error, $\overline{\delta\sigma} = \sigma_0/20$")
    ax_s.legend(fontsize=7)
    for a in (ax_c, ax_s):
        a.grid(alpha=0.3, which="both")
    fig.tight_layout()
    OUT.mkdir(parents=True, exist_ok=True)
    path = OUT / "trap_model_bench.png"
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main() -> None:
    conv = convergence()
    rows = speed()
    ratio = speedup(rows)
    st = stress()
    path = plot(conv, rows)
    (OUT / "trap_model_bench.json").write_text(json.dumps(
        {"convergence": conv, "speed": rows, "speedup": ratio, "stress": st}, indent=1))
    print(f"\nwrote {path} and {OUT / 'trap_model_bench.json'}")


if __name__ == "__main__":
    main()
