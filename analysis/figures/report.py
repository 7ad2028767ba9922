"""Figures the report draws itself, when no analysis drew them: the compaction overview."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from taplab.workflow import store

#: Random close packing of monodisperse spheres, the paper's reference for its Fig. 1.
PHI_RCP = 0.64


def compaction_overview(summary: Mapping[str, Any], path: Path) -> Path | None:
    """Packing fraction against tap number from ``summary["taps"]``, one colour per stage.

    Drawn only by the report and only when no analysis wrote a compaction figure, so that a
    run whose fits could not be made still shows how it compacted. Log tap axis: compaction
    under tapping is logarithmic in the tap number (Knight et al., PRE 51, 3957, 1995).
    """
    taps = [t for t in summary.get("taps", []) if isinstance(t, Mapping)]
    rows = [t for t in taps if isinstance(t.get("index"), (int, float))]
    if not rows:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    stages: list[str] = []
    for r in rows:
        if r.get("stage") not in stages:
            stages.append(r.get("stage"))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for k, stage in enumerate(stages):
        sel = [r for r in rows if r.get("stage") == stage]
        n = [r["index"] for r in sel]
        amp = sel[0].get("amplitude_m")
        tag = f"{stage} ({amp * 1e9:.0f} nm)" if isinstance(amp, (int, float)) else str(stage)
        for key, marker, what in (("phi_bulk", "o", "bulk"), ("phi_surface", "s", "surface")):
            vals = [r.get(key) for r in sel]
            if any(isinstance(v, (int, float)) for v in vals):
                ax.plot(n, [v if isinstance(v, (int, float)) else float("nan") for v in vals],
                        marker=marker, ls="-", ms=4, color=colours[k % len(colours)],
                        mfc="none" if what == "surface" else None,
                        label=f"{tag}, {what}")
    ax.axhline(PHI_RCP, color="grey", ls="--", lw=1)
    ax.text(0.01, PHI_RCP, " random close packing 0.64 (paper)", color="grey", fontsize=8,
            va="bottom", transform=ax.get_yaxis_transform())
    ax.set_xscale("log")
    ax.xaxis.set_major_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.xaxis.set_minor_formatter(matplotlib.ticker.FormatStrFormatter("%g"))
    ax.set_xlabel("tap number n")
    ax.set_ylabel("packing fraction φ [1]")
    ax.set_title("compaction, from summary.json (no fitted compaction figure yet)", fontsize=9)
    if ax.get_legend_handles_labels()[0]:  # a run may have no phi column yet
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    with store.atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    return path
