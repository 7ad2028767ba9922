"""Writing results so that a kill at any moment leaves the last complete version readable.

Every file goes to a temporary name beside its target, is flushed to disk, then renamed over
the target (``os.replace`` is atomic on POSIX). HDF5 datasets carry their unit in the
``units`` attribute (SI, spelt like ``"m"``, ``"N"``, ``"1"`` for dimensionless).
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

PART = ".part"


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)  # signal 0: existence only (PermissionError: exists, not ours)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return True


def sweep_stale(root: str | os.PathLike[str]) -> list[Path]:
    """Remove temporary files under ``root`` left by writers that were killed; return them.

    A temporary file is ``.<target>.<pid>.<random>.part``; it is stale when no process has that
    pid. Files of a live writer (or of the old unnamed form) are left alone.
    """
    removed = []
    for p in Path(root).rglob(f".*{PART}"):
        parts = p.name[: -len(PART)].split(".")
        pid = parts[-2] if len(parts) >= 4 else ""
        if pid.isdigit() and not _alive(int(pid)):
            with contextlib.suppress(OSError):
                p.unlink()
                removed.append(p)
    return removed


#: The process's umask, read once at import: reading it means setting it, and a file created
#: by another thread between the two calls would get mode 0666.
_UMASK = os.umask(0)
os.umask(_UMASK)


@contextlib.contextmanager
def atomic_path(target: str | os.PathLike[str], exclusive: bool = False) -> Iterator[Path]:
    """Yield a temporary path; on success rename it over ``target``, on failure remove it.

    With ``exclusive`` the file is linked to ``target`` only if no file is there
    (:class:`FileExistsError` otherwise): two writers never replace each other's file.
    """
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    # the writer's pid is in the name, so that a file left by a killed writer can be told from
    # one being written (sweep_stale)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.{os.getpid()}.", suffix=PART,
                               dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp creates 0600; give the file the mode a plain open() would
    os.chmod(tmp_path, 0o666 & ~_UMASK)
    try:
        yield tmp_path
        with open(tmp_path, "rb+") as fh:
            os.fsync(fh.fileno())
        if exclusive:
            os.link(tmp_path, target)  # fails if target exists, atomically
            tmp_path.unlink()
        else:
            os.replace(tmp_path, target)
        _fsync_dir(target.parent)
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def write_text_atomic(target: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``target`` atomically."""
    with atomic_path(target) as tmp:
        tmp.write_text(text)


def jsonable(obj: Any) -> Any:
    """``obj`` with numpy values as Python ones, tuples as lists, NaN and inf as ``None``."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not np.isfinite(obj):
        return None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def write_json_atomic(target: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented JSON atomically; NaN and inf become ``null``."""
    write_text_atomic(target, json.dumps(jsonable(data), indent=2, sort_keys=False) + "\n")


def read_json(path: str | os.PathLike[str]) -> Any:
    """Read a JSON file."""
    with open(path) as fh:
        return json.load(fh)


def put(group: Any, name: str, data: Any, units: str, description: str = "",
        compression: bool = True) -> Any:
    """Create (or replace) dataset ``name`` in an h5py group with its unit as an attribute.

    Parameters
    ----------
    group
        An open ``h5py.Group`` or ``h5py.File``.
    name
        Dataset name (may contain ``/``).
    data
        Array-like; strings are stored as variable-length UTF-8.
    units
        SI unit of the values, ``"1"`` when dimensionless.
    description
        One line saying what the values are.
    """
    import h5py

    if name in group:
        del group[name]
    arr = np.asarray(data)
    if arr.dtype.kind in "UO":
        arr = arr.astype(object)
        ds = group.create_dataset(name, data=arr, dtype=h5py.string_dtype())
    else:
        kw = {}
        if compression and arr.size > 1024:
            kw = {"compression": "gzip", "compression_opts": 4, "shuffle": True}
        ds = group.create_dataset(name, data=arr, **kw)
    ds.attrs["units"] = units
    if description:
        ds.attrs["description"] = description
    return ds
