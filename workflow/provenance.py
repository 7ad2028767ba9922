"""Where and by what code something was computed: the machine, the commit, the time.

A campaign record keeps them (:mod:`taplab.workflow.ledger`); each segment's record keeps the
commit of the code that ran it (:data:`RUNNING`), so that a pack resumed across sessions says
which code ran which part of it.
"""

from __future__ import annotations

import os
import platform
import subprocess
from datetime import UTC, datetime
from pathlib import Path
from typing import Any


def machine() -> dict[str, Any]:
    """The machine a pack ran on: its host name, an id that tells machines apart, its CPU."""
    ident = None
    for f in ("/etc/machine-id", "/proc/sys/kernel/random/boot_id"):
        try:
            ident = Path(f).read_text().strip() or None
        except OSError:
            continue
        if ident:
            break
    cpu = None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {"host": platform.node(), "machine_id": ident, "cpu": cpu,
            "cores": os.cpu_count()}


def code_commit() -> dict[str, Any]:
    """The commit of the taplab source that runs (``None`` outside a git checkout)."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], check=True,
                              capture_output=True, text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain",
                                "--untracked-files=no"], check=True, capture_output=True,
                               text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {"id": None, "dirty": None}
    return {"id": head or None, "dirty": bool(dirty)}


def now_utc() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")



#: The commit of the code this process runs: read when it starts (a commit made while it runs
#: is not the code it runs).
RUNNING = code_commit()
