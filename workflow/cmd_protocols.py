"""``taplab protocols``: list the shipped protocols, or check a protocol file."""

from __future__ import annotations

import argparse
import json

from taplab.workflow import protocol
from taplab.workflow.keys import markdown


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("protocols", help="list shipped protocols, or validate a protocol file",
                       description="Without argument, list the shipped protocols with their "
                       "stages. With a file, validate it and print its parameters (inputs and "
                       "derived numbers: time step, Gamma of each stage, bead count) as JSON.")
    p.add_argument("protocol", nargs="?", help="protocol file or name to validate and show")
    p.add_argument("--keys", action="store_true", help="print every protocol key with its "
                   "default, unit, allowed range and source, as a markdown table")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    if args.keys:
        print(markdown())
        return 0
    if args.protocol:
        found = protocol.read_variants(args.protocol)
        docs = {label or "": p.as_dict() for label, p in found}
        print(json.dumps(docs[""] if list(docs) == [""] else docs, indent=2))
        return 0
    for name, path in sorted(protocol.shipped().items()):
        found = protocol.read_variants(str(path))
        proto = found[0][1]
        stages = ", ".join(f"{s.kind}" + (f"({s.taps})" if hasattr(s, "taps") else "")
                           for s in proto.stages)
        sweep = f"  x{len(found)} variants" if len(found) > 1 else ""
        print(f"{name:18s} {proto.scene.cell.count(proto.scene.beads):6d} beads  {stages}{sweep}")
    return 0
