"""Square-wave bandwidth against gentleness: compaction per tap for 1, 3 and 5 harmonics.

From one prepared 6 x 6 x 6-diameter pack (shared through the stage cache), 4 taps of 50 nm
and of 300 nm for each number of odd harmonics; prints Gamma and the gain in phi (from the
centre of mass) and writes benchmarks/out/harmonics.json and .png. About 3 minutes on one core.

    .venv/bin/python benchmarks/bench_harmonics.py [--quick]
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import tempfile
from pathlib import Path

OUT = Path(__file__).parent / "out"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2 taps instead of 4, harmonics 1 and 5")
    args = ap.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="taplab-harm-"))
    os.environ["TAPLAB_CACHE"] = str(scratch / "cache")

    from taplab.workflow import protocol
    from taplab.workflow.runner import Runner, RunOptions

    taps = 2 if args.quick else 4
    base = {"scene": {"cell": {"window_x_diameters": 6.0, "window_y_diameters": 6.0,
                               "fill_height_diameters": 6.0},
                      "vibration": {"cycles": 3},
                      "relaxation": {"max_s": 5e-3, "quiet_ratio": 1e-8}},
            "stages": [{"kind": "prepare"}]}
    rows = []
    for h in ((1, 5) if args.quick else (1, 3, 5)):
        for amp in (50e-9, 300e-9):
            doc = copy.deepcopy(base)
            doc["scene"]["vibration"]["harmonics"] = h
            doc["stages"].append({"kind": "gentle", "amplitude_m": amp, "taps": taps,
                                  "keep_contacts": "none"})
            proto = protocol.from_dict(doc)
            s = Runner(proto, scratch / f"h{h}-{amp:g}", RunOptions(progress=False)).run()
            rows.append({"harmonics": h, "amplitude_m": amp,
                         "gamma": proto.scene.vibration.gamma(amp), "taps": taps,
                         "dphi_com": s["taps"][-1]["phi_com"] - s["initial"]["phi_com"],
                         "liggghts_s": s["liggghts_time_s"]})
            r = rows[-1]
            print(f"harmonics {h}  A = {amp * 1e9:4.0f} nm  Gamma = {r['gamma']:6.2f}  "
                  f"dphi after {taps} taps = {r['dphi_com']:.4f}", flush=True)
    OUT.mkdir(exist_ok=True)
    (OUT / "harmonics.json").write_text(json.dumps(rows, indent=2))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.5))
    for amp, mk in ((50e-9, "o"), (300e-9, "s")):
        sel = [r for r in rows if r["amplitude_m"] == amp]
        ax.plot([r["gamma"] for r in sel], [r["dphi_com"] for r in sel], mk + "-",
                label=f"{amp * 1e9:.0f} nm")
    ax.set_xscale("log")
    ax.set_xlabel("peak acceleration Γ = a_max / g")
    ax.set_ylabel(f"Δφ after {taps} taps")
    ax.axvline(1.0, color="grey", lw=0.8)
    ax.legend()
    fig.tight_layout()
    fig.savefig(OUT / "harmonics.png", dpi=120)


if __name__ == "__main__":
    main()
