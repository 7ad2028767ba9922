"""What every figure module needs from matplotlib: the headless pyplot and a safe save."""

from __future__ import annotations

from pathlib import Path

from taplab.workflow.store import atomic_path


def pyplot():
    """``matplotlib.pyplot`` on the Agg backend (imported on first use: matplotlib is heavy,
    and the commands that draw nothing should not pay for it)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path | str, dpi: int = 130, tight: bool = True) -> Path:
    """Write ``fig`` as a PNG at ``path`` (whole or not at all) and close it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", bbox_inches="tight" if tight else None)
    pyplot().close(fig)
    return path
