"""A protocol's input set as a mapping of file name to text (decks and mesh), for inspection.

Each tap stage is shown by the deck of its first segment; the runner renders the others as it
goes (they differ only in the tap range, the kept taps and the restart file they start from).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from taplab.workflow import deck
from taplab.workflow.mesh import write_cell
from taplab.workflow.protocol import Prepare, Protocol


def render(proto: Protocol, np_ranks: int = 1) -> dict[str, str]:
    """{relative path: text} of every stage's first deck and the cell mesh."""
    files: dict[str, str] = {}
    taps_done = 0
    for i, st in enumerate(proto.stages):
        name = f"stages/{i:02d}-{st.kind}/seg0000/deck.in"
        if isinstance(st, Prepare):
            files[name] = deck.render_prepare(proto, np_ranks)
            prev = f"stages/{i:02d}-{st.kind}/seg0000/end.restart"
            continue
        if st.taps == 0:
            continue
        seg_len = st.segment_taps
        a, b = taps_done + 1, taps_done + min(st.taps, seg_len)
        kp = [taps_done + t for t in st.kept("particles")] + [b]
        kc = [taps_done + t for t in st.kept("contacts")]
        rel = deck.relpath(Path(prev), Path(name).parent)
        files[name] = deck.render_taps(proto, i, a, b, rel, sorted(set(kp)), kc, np_ranks)
        prev = f"stages/{i:02d}-{st.kind}/seg0000/end.restart"
        taps_done += st.taps
    with tempfile.TemporaryDirectory() as tmp:
        g = deck.geometry(proto.scene, proto.stages[0].insert_phi)
        files["cell.stl"] = write_cell(proto.scene, g.wall_height, Path(tmp) / "c.stl").read_text()
    return files
