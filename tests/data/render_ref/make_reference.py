"""Regenerate the reference images of tests/test_render.py (run from the repository root).

    .venv/bin/python tests/data/render_ref/make_reference.py

Only after a deliberate change of how scenes look; say why in the commit message.
"""

from __future__ import annotations

import sys
from pathlib import Path

from PIL import Image

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))

from taplab.analysis import scene_render
from test_render import REF_PNG, reference_frame

if __name__ == "__main__":
    frame, spec = reference_frame()
    img = scene_render.render_image(frame, spec, (160, 160))
    Image.fromarray(img).save(REF_PNG)
    print(f"wrote {REF_PNG}")
