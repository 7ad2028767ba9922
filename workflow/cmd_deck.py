"""``taplab deck PROTOCOL --out DIR``: render decks and meshes without running anything."""

from __future__ import annotations

import argparse
from pathlib import Path

from taplab.workflow import protocol, render_all, store
from taplab.workflow.errors import InputError
from taplab.workflow.layout import PARAMS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "deck", help="render the LIGGGHTS decks and cell mesh of a protocol (nothing runs)",
        description="Write, for each stage, the deck of its first segment and the cell mesh, "
        "plus params.json with every input and derived number, into DIR. Decks are plain text: "
        "read them, diff them, run them by hand with 'liggghts -in deck.in'.")
    p.add_argument("protocol", help="protocol file (.toml) or shipped protocol name")
    p.add_argument("--out", type=Path, required=True, help="directory to write into")
    p.add_argument("--np", type=int, default=1, help="MPI ranks the decks are written for")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    # argparse hands '--np=--' through as [] without calling type=int
    if not isinstance(args.np, int) or args.np < 1:
        raise InputError("--np", args.np, "an integer >= 1")
    for label, proto in protocol.read_variants(args.protocol):
        out = args.out / label if label else args.out
        files = render_all.render(proto, np_ranks=args.np)
        for rel, text in files.items():
            target = out / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(text)
        store.write_json_atomic(out / PARAMS, proto.as_dict())
        for rel in files:
            print(out / rel)
    return 0
