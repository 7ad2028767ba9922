"""Regenerate the golden decks of the shipped ``tiny`` protocol.

    .venv/bin/python tests/data/golden/make_golden.py

Run it only when a deck change is intended, then read the diff (``git diff tests/data/golden``)
before committing: these files are what LIGGGHTS actually executes.
"""

from __future__ import annotations

from pathlib import Path

from taplab.workflow import protocol, render_all

HERE = Path(__file__).parent


def golden_files() -> dict[str, str]:
    """The files the golden test compares: tiny's decks (1 and 2 ranks) and its cell mesh."""
    proto = protocol.read("tiny")
    files = {f"np1/{k}": v for k, v in render_all.render(proto, 1).items()}
    files.update({f"np2/{k}": v for k, v in render_all.render(proto, 2).items()
                  if k.endswith(".in")})
    return files


if __name__ == "__main__":
    for rel, text in golden_files().items():
        target = HERE / "tiny" / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text)
        print(target)
