"""The window control from the ledger alone: do β and α belong to the pile or to the probe?

Every record of a campaign keeps its pack's rest states (float32 positions), so the speckle
can be computed again with another probe slab or other optics without LIGGGHTS and without
the run directory. This script does so for each variant below and gives, cell by cell, the
paired differences pack K with the variant minus pack K with the shipped probe (the same
pack, the same taps: only where and how the speckle looks differs), mean ± sem over the
packs that pass every control, their Student-t 95 % interval and whether it excludes 0.

Variants (one at a time, the others as shipped: slab centre at 1/3 of the pile's height,
6 diameters thick, 2 diameters from the side walls, L/l* as the records'):

    h0.2, h0.5, h0.7   the slab's centre at 0.2, 0.5, 0.7 of the pile's height
    t12                the slab 12 diameters thick (most of the pile)
    L8, L20            the cell 8 and 20 transport lengths thick (the Mie estimate of l*
                       gives 8-15, taplab.analysis.dws.DEFAULT_L_OVER_LSTAR)

    .venv/bin/python benchmarks/bench_probe_window.py                  # fig3, ~1 min a variant
    .venv/bin/python benchmarks/bench_probe_window.py --campaign convergence --cells base

Writes ``benchmarks/out/probe_window_CAMPAIGN.json``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from taplab.analysis import campaign_stats as cs
from taplab.analysis import dws
from taplab.analysis.pipeline import campaign_report as cr
from taplab.analysis.pipeline.numtext import interval, num

OUT = Path(__file__).parent / "out"
SHIPPED = dws.ProbeVolume()
VARIANTS: dict[str, dict] = {
    "h0.2": {"probe": dws.ProbeVolume(relative_height=0.2)},
    "h0.5": {"probe": dws.ProbeVolume(relative_height=0.5)},
    "h0.7": {"probe": dws.ProbeVolume(relative_height=0.7)},
    "t12": {"probe": dws.ProbeVolume(thickness_d=12.0)},
    "L8": {"optics": dws.Optics(L_over_lstar=8.0)},
    "L20": {"optics": dws.Optics(L_over_lstar=20.0)},
}


def per_pack(numbers: dict, cell: str) -> dict[int, dict[str, float | None]]:
    """beta and alpha of the cell's packs that pass every control, by pack."""
    block = next(c for c in numbers["cells"] if c["name"] == cell)
    return {m["replica"]: {"beta": m.get("beta"), "alpha": m.get("alpha")}
            for m in block["members"] if m.get("controls_passed") is True}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--campaign", default="fig3")
    ap.add_argument("--cells", nargs="*", default=["taps=20", "taps=120"])
    ap.add_argument("--ledger", type=Path, default=Path("ledger"))
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS))
    args = ap.parse_args()

    def numbers(**kw) -> dict:
        out = cr.report_numbers(args.campaign, args.ledger, **kw)
        out.pop("_packs")
        return out

    ref = numbers()
    rows = []
    for name in args.variants:
        var = numbers(**VARIANTS[name])
        for cell in args.cells:
            a, b = per_pack(var, cell), per_pack(ref, cell)
            row = {"variant": name, "cell": cell}
            for q in ("beta", "alpha"):
                d = cs.paired({k: v[q] for k, v in a.items()}, {k: v[q] for k, v in b.items()})
                row[q] = {"shipped": [b[k][q] for k in sorted(b)],
                          "variant": [a[k][q] for k in sorted(a)], **d}
            rows.append(row)
            print(f"{name:5s} {cell:9s} " + "  ".join(
                f"d{q} {interval(row[q]['mean'], row[q]['ci95'], 2)} (sem "
                f"{num(row[q]['sem'], 2)}){' resolved' if row[q]['resolved'] else ''} "
                "(per pack " + ", ".join(f"{v:+.2f}" for v in row[q]["per_pack"].values()
                                         if v is not None) + ")"
                for q in ("beta", "alpha")), flush=True)
    OUT.mkdir(exist_ok=True)
    path = OUT / f"probe_window_{args.campaign}.json"
    path.write_text(json.dumps({"campaign": args.campaign, "shipped_probe": vars(SHIPPED),
                                "rows": rows}, indent=1, default=str))
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
