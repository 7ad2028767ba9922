"""The protocol keys as a markdown table, generated from the dataclass fields themselves."""

from __future__ import annotations

import dataclasses

from taplab.workflow.fields import allowed_text
from taplab.workflow.protocol import Prepare, TapStage
from taplab.workflow.scene import Beads, Cell, Fluid, Numerics, Relaxation, Vibration

SECTIONS = (("scene.beads", Beads), ("scene.fluid", Fluid), ("scene.cell", Cell),
            ("scene.vibration", Vibration), ("scene.relaxation", Relaxation),
            ("scene.numerics", Numerics), ("[[stages]] kind = prepare", Prepare),
            ("[[stages]] kind = compact / gentle / reset / null", TapStage))


def markdown() -> str:
    """Every key of a protocol file: table, key, default, unit, allowed values, meaning."""
    rows = ["| table | key | default | unit | allowed | meaning (source) |",
            "|---|---|---|---|---|---|"]
    for table, cls in SECTIONS:
        for f in dataclasses.fields(cls):
            m = f.metadata
            default = f.default if f.default is not dataclasses.MISSING else "required"
            doc = m.get("doc", "")
            if m.get("source"):
                doc = f"{doc} ({m['source']})" if doc else m["source"]
            allowed = allowed_text(m) if (m.get("lo") is not None or m.get("hi") is not None
                                         or m.get("choices")) else ""
            rows.append(f"| `{table}` | `{f.name}` | `{default}` | {m.get('unit', '')} | "
                        f"{allowed} | {doc} |")
    return "\n".join(rows)
