"""A protocol's input set as a mapping of file name to text (decks and mesh), for inspection.

Each tap stage is shown by the deck of its first segment (``segments=2``: and of its second,
which does not re-settle after a modulus ramp); the runner renders the others as it goes
(they differ only in the tap range, the kept taps and the restart file they start from). The
segments keep what the runner's keep (:func:`taplab.workflow.schedule.segment_kept`), as if
every earlier stage ran all its taps.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from taplab.workflow import deck, schedule
from taplab.workflow.mesh import write_cell
from taplab.workflow.protocol import Prepare, Protocol


def render(proto: Protocol, np_ranks: int = 1, segments: int = 1) -> dict[str, str]:
    """{relative path: text} of every stage's first ``segments`` decks and the cell mesh."""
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
        for j in range(segments):
            a, b = j * seg_len + 1, min(st.taps, (j + 1) * seg_len)
            if a > st.taps:
                break
            name = f"stages/{i:02d}-{st.kind}/seg{j:04d}/deck.in"
            kp, kc = schedule.segment_kept(st, taps_done, a, b)
            rel = deck.relpath(Path(prev), Path(name).parent)
            files[name] = deck.render_taps(proto, i, taps_done + a, taps_done + b, rel, kp,
                                           kc, np_ranks, first_segment=j == 0)
            prev = f"stages/{i:02d}-{st.kind}/seg{j:04d}/end.restart"
        taps_done += st.taps
    with tempfile.TemporaryDirectory() as tmp:
        g = deck.geometry(proto.scene, proto.stages[0].insert_phi)
        files["cell.stl"] = write_cell(proto.scene, g.wall_height, Path(tmp) / "c.stl").read_text()
    return files
