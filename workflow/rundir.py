"""A run directory: its identity (params.json), its lock, and what is already finished.

The directory is keyed by the hash of the protocol's inputs. Opening an existing directory with
other parameters is refused with the list of keys that differ; a second process on the same
directory is refused by an advisory lock (``fcntl.flock``), released by the kernel if the
holder dies.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any, TextIO

from taplab.workflow import store
from taplab.workflow.errors import ConfigError, DataError, InputError
from taplab.workflow.layout import RunLayout
from taplab.workflow.protocol import Protocol


def _flatten(obj: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(obj, dict):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            out.update(_flatten(v, f"{prefix}.{k}" if prefix else str(k)))
        return out
    if isinstance(obj, list):
        out = {f"{prefix}.length": len(obj)} if prefix else {}
        for i, v in enumerate(obj):
            out.update(_flatten(v, f"{prefix}[{i}]"))
        return out
    return {prefix: obj}


def differing_keys(a: dict[str, Any], b: dict[str, Any]) -> list[str]:
    """Dotted keys whose values differ between two nested mappings."""
    fa, fb = _flatten(a), _flatten(b)
    return sorted(k for k in set(fa) | set(fb) if fa.get(k, "<absent>") != fb.get(k, "<absent>"))


class RunDir:
    """One run directory bound to one protocol."""

    def __init__(self, root: Path, proto: Protocol):
        self.layout = RunLayout(Path(root))
        self.proto = proto

    @property
    def root(self) -> Path:
        return self.layout.root

    def prepare(self) -> None:
        """Create the directory and params.json, or check that it belongs to this protocol."""
        self.root.mkdir(parents=True, exist_ok=True)
        params = self.proto.as_dict()
        params["inputs"] = self.proto.inputs()
        if self.layout.params.exists():
            try:
                old = store.read_json(self.layout.params)
            except ValueError as exc:
                raise DataError(f"{self.layout.params} is damaged ({exc}): it identifies the "
                                "run; restore it or run in a new directory") from None
            if old.get("run_hash") != params["run_hash"]:
                diff = differing_keys(old.get("inputs", {}), params["inputs"])
                shown = ", ".join(diff[:8]) + (" ..." if len(diff) > 8 else "")
                raise InputError("--out", str(self.root),
                                 "an empty directory or one holding a run of the same "
                                 f"parameters (this one differs in: {shown})")
            return
        store.write_json_atomic(self.layout.params, params)

    @contextlib.contextmanager
    def locked(self) -> Iterator[None]:
        """Hold the run's lock; refuse if another process holds it."""
        self.root.mkdir(parents=True, exist_ok=True)
        fh = self._acquire()
        try:
            fh.seek(0)
            fh.truncate()
            fh.write(str(os.getpid()))
            fh.flush()
            yield
        finally:
            # unlinked while still locked: whoever opened this file meanwhile sees it stale
            with contextlib.suppress(OSError):
                self.layout.lock.unlink()
            with contextlib.suppress(OSError):
                fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
            fh.close()

    def _acquire(self) -> TextIO:
        """Open and lock the lock file, making sure it is still the one at its path."""
        while True:
            fh = open(self.layout.lock, "a+")
            try:
                fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                fh.seek(0)
                holder = fh.read().strip() or "unknown"
                fh.close()
                raise ConfigError(f"another taplab process (pid {holder}) is working on "
                                  f"{self.root}; wait for it or stop it first") from None
            # a holder that finished between our open and our lock has unlinked the file:
            # a lock on that orphan would exclude nobody, so take the new one
            try:
                same = os.stat(self.layout.lock).st_ino == os.fstat(fh.fileno()).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return fh
            fh.close()


def holder(layout: RunLayout) -> int | None:
    """Pid of the live process working on a run directory, or ``None``.

    A ``lock`` file left by a killed run is stale: the kernel released its lock with the
    process. Commands that only read a run should ask this rather than whether the file exists.
    The probe holds a shared lock for a moment; a run starting in that moment is refused.

    Parameters
    ----------
    layout
        The run directory's layout.
    """
    try:
        fh = open(layout.lock)
    except FileNotFoundError:
        return None
    with fh:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            text = fh.read().strip()
            return int(text) if text.isdigit() else -1
        fcntl.flock(fh.fileno(), fcntl.LOCK_UN)
        return None
