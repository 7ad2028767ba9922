"""Derived dumps for tests: what ``dump local`` would write with other columns or names.

The values stay those that LIGGGHTS wrote (tests/data/contacts); only which columns are
kept, their names or where the file ends change.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

from taplab.workflow.cli import main


def read_lines(src: Path) -> list[str]:
    opener = gzip.open if str(src).endswith(".gz") else open
    with opener(src, "rt") as fh:
        return fh.read().splitlines(keepends=True)


def rewrite(src: Path, dst: Path, names_of, keep=None) -> Path:
    """Rewrite every snapshot: ``names_of(names)`` gives the new header names of the kept
    columns ``keep(names)`` (indices; all by default)."""
    lines = read_lines(src)
    out, k, n = [], 0, 0
    while k < len(lines):
        line = lines[k]
        if line.startswith("ITEM: NUMBER OF"):
            n = int(lines[k + 1])
        parts = line.split()
        if parts[:1] == ["ITEM:"] and parts[1] in ("ENTRIES", "CONTACTS"):
            names = parts[2:]
            idx = list(range(len(names))) if keep is None else keep(names)
            out.append(f"ITEM: {parts[1]} " + " ".join(names_of([names[i] for i in idx]))
                       + " \n")
            for row in lines[k + 1:k + 1 + n]:
                vals = row.split()
                out.append(" ".join(vals[i] for i in idx) + " \n")
            k += 1 + n
            continue
        out.append(line)
        k += 1
    dst.write_text("".join(out))
    return dst


def subset(src: Path, dst: Path, columns: list[str]) -> Path:
    """Keep the columns named ``columns`` (e.g. ``c_pc[1]``), in that order."""
    return rewrite(src, dst, lambda names: names, lambda names: [names.index(c) for c in columns])


def renamed(src: Path, dst: Path) -> Path:
    """Column names that are not c_ID[k] (a file from another tool)."""
    return rewrite(src, dst, lambda names: [f"v{k}" for k in range(len(names))])


def cut(src: Path, dst: Path, drop: int) -> Path:
    """The file without its last ``drop`` bytes (a running or killed job)."""
    raw = b"".join(line.encode() for line in read_lines(src))
    dst.write_bytes(raw[: len(raw) - drop])
    return dst


def snapshots(src: Path, dst: Path, keep) -> Path:
    """Keep the snapshots whose index (0-based) is in ``keep``, in the file's order."""
    lines = read_lines(src)
    starts = [k for k, line in enumerate(lines) if line.startswith("ITEM: TIMESTEP")]
    ends = [*starts[1:], len(lines)]
    spans = enumerate(zip(starts, ends, strict=True))
    dst.write_text("".join("".join(lines[a:b]) for i, (a, b) in spans if i in keep))
    return dst


def run(capsys, *args):
    """``taplab contacts ARGS``: (exit code, stdout, stderr), never a traceback."""
    rc = main(["contacts", *map(str, args)])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    return rc, out, err


def rows(capsys, *args):
    """The rows ``taplab contacts ARGS --json`` prints (exit 0), and its stderr."""
    rc, out, err = run(capsys, *args, "--json")
    assert rc == 0, err
    return json.loads(out), err
