"""Finished stages shared between run directories, keyed by the hash of the stage prefix.

Two protocols whose scene and first k stages are equal produce the same files for those
stages (decks name the stage key, not the run), so a finished stage is stored once under
``CACHE/<stage hash>/`` and linked into any run that needs it instead of being recomputed.
The cache is ``$TAPLAB_CACHE`` (``off`` disables it), else ``$XDG_CACHE_HOME/taplab/stages``,
else ``~/.cache/taplab/stages``. Files are hard-linked when cache and run share a file system.

Runs side by side that need the same unfinished stage (the members of a sweep share their
preparation) would each compute it. :func:`claim` makes that stage's computation exclusive:
the first run to claim the key computes and stores it, the others wait on the lock, then
fetch it. The lock is an ``flock`` on a file beside the entry (and, for the threads of one
process, a thread lock), so the operating system releases it when its holder dies; a waiter
that then finds no entry computes the stage itself.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
import shutil
import threading
import time
from collections.abc import Callable, Iterator
from importlib import resources
from pathlib import Path

COMPLETE = "COMPLETE"


def code_key() -> str:
    """Digest of the deck templates: a cached stage is only reused by the same decks."""

    h = hashlib.sha256()
    root = resources.files("taplab.inputs") / "templates"
    for p in sorted(root.iterdir(), key=lambda p: p.name):
        if p.name.endswith(".j2"):
            h.update(p.name.encode() + b"\0" + p.read_bytes())
    return h.hexdigest()[:8]


def cache_root() -> Path | None:
    """The stage cache directory, or ``None`` when disabled."""
    env = os.environ.get("TAPLAB_CACHE")
    if env is not None:
        return None if env.strip().lower() in ("", "off", "0", "none") else Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "taplab" / "stages"


#: How often a run waiting on a claim looks again (s): a claim is held for minutes to hours.
POLL_S = 0.5

# Threads of one process claim through these first: on some network file systems Linux turns
# flock into a POSIX lock, which belongs to the process, so threads would not exclude each other.
_THREAD_LOCKS: dict[str, threading.Lock] = {}
_GUARD = threading.Lock()
_STOP = threading.Event()


def stop_waiting() -> None:
    """Make every run of this process that waits on a claim give up (an interrupted set)."""
    _STOP.set()


def allow_waiting() -> None:
    """Undo :func:`stop_waiting` (a new set of runs starts)."""
    _STOP.clear()


def _wait(try_once: Callable[[], bool], note: Callable[[], None]) -> None:
    """Call ``try_once`` until it succeeds; ``note`` before the first wait."""
    if try_once():
        return
    note()
    while not try_once():
        if _STOP.is_set():
            raise KeyboardInterrupt("stopped waiting for a stage another run computes")
        time.sleep(POLL_S)


def _try_flock(fd: int) -> bool:
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return False
    return True


def _open_lock(path: Path) -> int | None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # flock works on a read-only descriptor: a lock file another user made still serves
        return os.open(path, os.O_RDONLY | os.O_CREAT, 0o666)
    except OSError:
        return None


@contextlib.contextmanager
def claim(root: Path | None, key: str, on_wait: Callable[[], None] | None = None
          ) -> Iterator[None]:
    """Hold the exclusive right to compute stage ``key`` for the duration of the block.

    Parameters
    ----------
    root
        The cache directory (:func:`cache_root`); ``None``: no cache, nothing to hold.
    key
        The stage's hash (:meth:`~taplab.workflow.protocol.Protocol.stage_hash`).
    on_wait
        Called once, before waiting, when another run (process or thread) holds the claim.

    Inside the block, :func:`fetch` first: a run that waited finds the stage stored. A cache
    that cannot hold a lock file (read-only, full) or a file system without ``flock`` still
    runs the block, claimed among this process's threads only. A waiter gives up with
    ``KeyboardInterrupt`` after :func:`stop_waiting`.
    """
    if root is None:
        yield
        return
    path = root / f".{key}-{code_key()}.lock"
    with _GUARD:
        tlock = _THREAD_LOCKS.setdefault(str(path), threading.Lock())
    noted: list[bool] = []

    def note() -> None:
        if not noted and on_wait is not None:
            on_wait()
        noted.append(True)

    _wait(lambda: tlock.acquire(blocking=False), note)
    try:
        fd = _open_lock(path)
        try:
            if fd is not None:
                try:
                    _wait(lambda: _try_flock(fd), note)
                except OSError:  # no locks on this file system (ENOLCK): threads only
                    pass
            yield
        finally:
            if fd is not None:
                os.close(fd)  # closing the descriptor releases the lock
    finally:
        tlock.release()


def _link_tree(src: Path, dst: Path) -> None:
    def link(s: str, d: str) -> None:
        try:
            os.link(s, d)
        except OSError:
            shutil.copy2(s, d)

    shutil.copytree(src, dst, copy_function=link)


def has(root: Path | None, key: str) -> bool:
    """Whether the cache holds the finished stage ``key`` (of these decks)."""
    return root is not None and (root / f"{key}-{code_key()}" / COMPLETE).exists()


def entry(root: Path | None, key: str) -> Path | None:
    """The directory of the finished stage ``key`` in the cache, or None."""
    return root / f"{key}-{code_key()}" if has(root, key) else None


def fetch(root: Path | None, key: str, stage_dir: Path) -> bool:
    """Put the cached stage ``key`` at ``stage_dir`` if the cache has it; True if it did."""
    src = entry(root, key)
    if src is None:
        return False
    if stage_dir.exists():
        shutil.rmtree(stage_dir)
    stage_dir.parent.mkdir(parents=True, exist_ok=True)
    _link_tree(src, stage_dir)
    (stage_dir / COMPLETE).unlink(missing_ok=True)
    return True


def store(root: Path | None, key: str, stage_dir: Path) -> None:
    """Copy a finished stage into the cache (atomically: a temporary name, then rename)."""
    if root is None:
        return
    key = f"{key}-{code_key()}"
    if (root / key / COMPLETE).exists():
        return
    root.mkdir(parents=True, exist_ok=True)
    # per process and thread: the runs of a replica set store from threads of one process
    tmp = root / f".{key}.{os.getpid()}-{threading.get_ident()}.part"
    with contextlib.suppress(FileNotFoundError):
        shutil.rmtree(tmp)
    try:
        _link_tree(stage_dir, tmp)
        (tmp / COMPLETE).write_text(key + "\n")
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(root / key)
        os.replace(tmp, root / key)
    except OSError:
        shutil.rmtree(tmp, ignore_errors=True)
