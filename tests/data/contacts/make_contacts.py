"""Regenerate the golden contact dumps of this folder with the real LIGGGHTS.

    .venv/bin/python tests/data/contacts/make_contacts.py [--liggghts liggghts]

Runs ``poly.in``, ``clumps.in`` and ``damped.in`` (README.md says what they model; about
25 s on one core)
in a temporary folder and copies the dumps that the tests use here, the large ones gzipped
without a time stamp so that a rerun on the same build gives the same bytes. Run it only
when a change of the decks is intended, then read ``git diff --stat tests/data/contacts``.
"""

from __future__ import annotations

import argparse
import gzip
import shutil
import subprocess
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
#: deck -> (dump written, name kept here); a ".gz" name is gzipped
KEEP = {
    "poly.in": (("pairs.dump", "pairs.dump.gz"), ("pairs_permuted.dump", "pairs_permuted.dump.gz"),
                ("pairs_all.dump", "pairs_all.dump.gz"), ("walls.dump", "walls.dump"),
                ("walls_all.dump", "walls_all.dump"), ("atoms.dump", "atoms.dump"),
                ("atoms_first.dump", "atoms_first.dump")),
    "clumps.in": (("clumps_pairs.dump", "clumps_pairs.dump"),
                  ("clumps_walls.dump", "clumps_walls.dump"),
                  ("clumps_atoms.dump", "clumps_atoms.dump")),
    "damped.in": (("damped_pairs.dump", "damped_pairs.dump.gz"),
                  ("damped_atoms.dump", "damped_atoms.dump.gz")),
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--liggghts", default="liggghts")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        shutil.copy(HERE / "floor.stl", tmp / "floor.stl")
        for deck, files in KEEP.items():
            shutil.copy(HERE / deck, tmp / deck)
            # -screen /dev/null, not none: LIGGGHTS 3.8 segfaults with meshes and no screen
            subprocess.run([args.liggghts, "-in", deck, "-log", f"{deck}.log", "-screen",
                            "/dev/null"], cwd=tmp, check=True, timeout=900)
            for made, kept in files:
                data = (tmp / made).read_bytes()
                if kept.endswith(".gz"):
                    data = gzip.compress(data, compresslevel=9, mtime=0)
                (HERE / kept).write_bytes(data)
                print(HERE / kept)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
