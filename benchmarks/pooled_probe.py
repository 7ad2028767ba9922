"""A probe pooled over independent packs: is the burst-wise aging a small-window effect?

    .venv/bin/python benchmarks/pooled_probe.py RUN RUN [RUN ...] [--markdown]
        [--probe HEIGHT,THICKNESS_D,WALL_MARGIN_D]

On the 238-bead reference window tau(t_w) grows in bursts at t_w^1.2-1.6 and rests on
plateaus between them (docs/results.md, 2026-12-17 evening). The paper's probe averages over
a volume far larger than one window. This tool forms the synthetic speckle of one probe made
of the given packs (:func:`taplab.analysis.aging.pool`: at each pair of states, X is the
bead-weighted mean of the packs' X) and fits it as ``taplab fit`` fits one pack: tau(t_w),
alpha, beta over all t_w and within each decade of t_w. It prints each pack's numbers, then
the pooled probe's. If the bursts belong to the window, the pooled tau(t_w) is smoother than
each pack's: its beta by decade varies less. Two or three packs are a weak test of that;
the runs must share their kept-state schedule (the pairs pooled are those all packs have).
``--probe`` sets the probe slab (``taplab fit``'s ``--probe-height``, ``--probe-thickness``,
``--wall-margin``; default 1/3, 6 d, 2 d: ~80 of the window's 238 beads): ``0.5,20,0.5``
probes nearly the whole window, a second test of the same question on each pack alone.
Nothing is run.
"""

from __future__ import annotations

import sys
from pathlib import Path

from taplab.analysis import aging, dws
from taplab.analysis.pipeline.fit import aging_block, analyse_aging
from taplab.analysis.pipeline.numtext import interval


def _ci(block: dict) -> str:
    return interval(block.get("value"), block.get("ci95"))


def row(name: str, res: aging.AgingResult) -> dict:
    """The numbers of one analysis (a pack's or the pooled probe's)."""
    out = aging_block(res)
    tau = out["tau"]["tau"]
    return {"name": name, "beads": int(res.n_particles.max()), "n_tw": len(tau),
            "tau": (min(tau), max(tau)) if tau else (None, None),
            "alpha": _ci(out["alpha"]), "beta": _ci(out["beta"]),
            "by_decade": "; ".join(_ci(b) for b in out["beta_by_decade"]) or "n/a",
            "within_lags": f"{_ci(out['beta_within_lags'])} "
                           f"({len(out['beta_within_lags']['t_w_left_out'])} left out)"}


def main(argv: list[str]) -> int:
    markdown = "--markdown" in argv
    args = [a for a in argv if a != "--markdown"]
    probe = None
    if "--probe" in args:
        k = args.index("--probe")
        height, thickness, margin = (float(v) for v in args[k + 1].split(","))
        probe = dws.ProbeVolume(relative_height=height, thickness_d=thickness,
                                wall_margin_d=margin)
        del args[k:k + 2]
    runs = [Path(a) for a in args]
    if len(runs) < 2:
        print(__doc__)
        return 2
    results = [analyse_aging(r, probe=probe) for r in runs]
    rows = [row(str(r), res) for r, res in zip(runs, results, strict=True)]
    rows.append(row(f"pooled ({len(runs)} packs)", aging.pool(results)))
    if markdown:
        print("| probe | beads | t_w fitted | τ: min, max [taps] | α [95 %] | β [95 %] | "
              "β by decade of t_w (1–10, 10–100, ...) | β, τ within lags |")
        print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        lo, hi = r["tau"]
        span = "n/a" if lo is None else f"{lo:.1f}, {hi:.1f}"
        if markdown:
            print(f"| {r['name']} | {r['beads']} | {r['n_tw']} | {span} | {r['alpha']} | "
                  f"{r['beta']} | {r['by_decade']} | {r['within_lags']} |")
        else:
            print(f"{r['name']}: {r['beads']} probe beads, tau {span} taps over {r['n_tw']} "
                  f"t_w, alpha {r['alpha']}, beta {r['beta']}, by decade {r['by_decade']}, "
                  f"within lags {r['within_lags']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
