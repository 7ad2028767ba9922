"""The ledger: one record per finished pack of a campaign, committed with the code.

Run directories die with the machine; a record is what lasts of a pack. It lives in
``LEDGER/CAMPAIGN/CELL/pack=K.DECKS.json`` with its arrays beside it (``.h5``): ``DECKS`` is
the first 8 hex digits of the digest of the decks the cell's protocol renders
(:func:`decks_digest`), so that code which changes a deck (and with it the trajectory) makes
new records beside the old ones, which a cell's statistics then keep apart.

A record is written only from a complete, analysed run (the caller's duty), atomically (the
arrays first, the JSON last: a record without its JSON does not exist), and never silently
replaced: a second record of the same pack on the same decks whose physics differs (its
``digest``) is written beside the first as ``pack=K.DECKS.DIGEST.json`` and reported.

What a record holds is listed in docs/campaigns.md; :func:`read_records` checks the keys every
reader relies on and names the file of a record that does not parse (exit 2).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import re
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from taplab.workflow import deck, render_all, store
from taplab.workflow.errors import DataError
from taplab.workflow.protocol import Prepare, Protocol, TapStage

#: Version of the record's layout; a reader refuses a newer one.
FORMAT = 1
#: The ledger directory when neither ``--ledger`` nor ``$TAPLAB_LEDGER`` names one.
DEFAULT_ROOT = "ledger"
_NAME = re.compile(r"^pack=(\d+)\.([0-9a-f]{8})(?:\.([0-9a-f]{8}))?\.json$")

#: Keys every record must have, and the types a reader relies on.
REQUIRED: dict[str, tuple[type, ...]] = {
    "format": (int,), "campaign": (str,), "cell": (str,), "pack": (int,), "seed": (int,),
    "decks_sha256": (str,), "digest": (str,), "n_particles": (int,), "gentle_taps": (int,),
    "controls_passed": (bool, type(None)), "taps": (list,), "cost": (dict,),
    "arrays": (dict,), "fit": (dict,),
}


def root_dir(given: str | os.PathLike[str] | None = None) -> Path:
    """The ledger directory: ``given``, else ``$TAPLAB_LEDGER``, else ``./ledger``."""
    return Path(given or os.environ.get("TAPLAB_LEDGER") or DEFAULT_ROOT)


# -- what a record is keyed by ----------------------------------------------------------------
def _without_comments(text: str) -> str:
    # a comment changes no trajectory: only commands key a record
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("#"))


def decks_digest(proto: Protocol, np_ranks: int = 1) -> str:
    """SHA-256 of the decks a protocol renders, the same for every pack of a cell.

    Each stage contributes the deck of its first segment (its modulus ramp, if any) and of a
    later one, rendered as if every earlier stage ran all its taps; the preparation's seed is
    set to a fixed value so that packs (replicas) of one cell agree. Comments are left out. So
    the digest changes when code changes what LIGGGHTS is told, for this protocol at this rank
    count, and not when a pack stops a compaction earlier than another.
    """
    prep = proto.stages[0]
    assert isinstance(prep, Prepare)
    proto = dataclasses.replace(proto, stages=[dataclasses.replace(prep, seed=10007),
                                               *proto.stages[1:]])
    h = hashlib.sha256(_without_comments(deck.render_prepare(proto, np_ranks)).encode())
    done = 0
    for i, st in enumerate(proto.stages):
        if not isinstance(st, TapStage) or st.taps == 0:
            continue
        seg = st.segment_taps
        spans = [(1, min(seg, st.taps), True)]
        if st.taps > seg:
            spans.append((seg + 1, min(2 * seg, st.taps), False))
        for a, b, first in spans:
            kp = [done + t for t in st.kept("particles") if a <= t <= b]
            kc = [done + t for t in st.kept("contacts") if a <= t <= b]
            text = deck.render_taps(proto, i, done + a, done + b, "../restart", kp, kc,
                                    np_ranks, first_segment=first)
            h.update(_without_comments(text).encode())
        done += st.taps
    return h.hexdigest()


def mesh_digest(proto: Protocol) -> str:
    """SHA-256 of the cell mesh (STL text) the protocol's decks read: the walls move the
    trajectory as the decks do, and they live in a file of their own."""
    files = render_all.render(proto, 1)
    return hashlib.sha256(files["cell.stl"].encode()).hexdigest()


def ran_decks_digest(run_dir: Path) -> str:
    """SHA-256 of the text of every deck a run directory's segments ran, in order."""
    h = hashlib.sha256()
    for d in sorted(Path(run_dir).glob("stages/*/seg*/deck.in")):
        h.update(d.read_bytes())
    return h.hexdigest()


def content_digest(taps: list[dict[str, Any]], arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 of a record's physics: its per-tap table and its arrays (not costs or times)."""
    h = hashlib.sha256(json.dumps(store.jsonable(taps), sort_keys=True,
                                  separators=(",", ":")).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        if a.dtype.kind in "UO":
            h.update(f"{name}:{a.tolist()}".encode())
            continue
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


# -- records ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class Record:
    """One record as read from the ledger: its JSON, where it is, and its arrays' file."""

    path: Path
    data: dict[str, Any]

    @property
    def campaign(self) -> str:
        return self.data["campaign"]

    @property
    def cell(self) -> str:
        return self.data["cell"]

    @property
    def pack(self) -> int:
        return self.data["pack"]

    @property
    def decks(self) -> str:
        return self.data["decks_sha256"]

    @property
    def mesh(self) -> str | None:
        """The digest of the cell mesh it ran (``None`` in records made before it was kept)."""
        return self.data.get("mesh_sha256")

    def ran_on(self, decks: str, mesh: str | None) -> bool:
        """Whether it ran these decks and this mesh (a record without a mesh digest: the
        decks decide)."""
        return self.decks == decks and (self.mesh is None or mesh is None or self.mesh == mesh)

    @property
    def duplicate(self) -> bool:
        """A second record of a pack whose physics differs from the first's."""
        m = _NAME.match(self.path.name)
        return bool(m and m.group(3))

    @property
    def controls_passed(self) -> bool | None:
        return self.data["controls_passed"]

    @property
    def particle_steps(self) -> float:
        return float(self.data["cost"].get("particle_steps") or 0.0)

    @property
    def arrays_path(self) -> Path:
        return self.path.with_name(self.data["arrays"]["file"])

    def arrays(self) -> dict[str, Any]:
        """The record's arrays, ``{"path/of/dataset": array}``, their units in ``units``.

        Raises
        ------
        DataError
            When the file is missing or not the one the record was written with.
        """
        import h5py

        path = self.arrays_path
        want = self.data["arrays"].get("sha256")
        if not path.is_file():
            raise DataError(f"{self.path}: its arrays {path.name} are missing")
        if want and _sha256(path) != want:
            raise DataError(f"{path}: not the file the record {self.path.name} was written with "
                            "(its SHA-256 differs)")
        out: dict[str, Any] = {"units": {}}
        with h5py.File(path, "r") as h5:
            def visit(name: str, obj: Any) -> None:
                if isinstance(obj, h5py.Dataset):
                    v = obj[()]
                    out[name] = v.decode() if isinstance(v, bytes) else v
                    out["units"][name] = obj.attrs.get("units", "")
            h5.visititems(visit)
            out["attrs"] = {k: (v.decode() if isinstance(v, bytes) else v)
                            for k, v in h5.attrs.items()}
        return out


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def check_record(data: Any, where: Path) -> dict[str, Any]:
    """Refuse a record whose JSON lacks a key readers rely on or has it of the wrong type."""
    if not isinstance(data, dict):
        raise DataError(f"{where}: not a ledger record (a JSON object)")
    for key, types in REQUIRED.items():
        if key not in data:
            raise DataError(f"{where}: ledger record without {key!r}")
        v = data[key]
        if not isinstance(v, types) or (isinstance(v, bool) and bool not in types):
            raise DataError(f"{where}: ledger record's {key!r} is {v!r}, not "
                            + " or ".join(t.__name__ for t in types))
    if data["format"] > FORMAT:
        raise DataError(f"{where}: ledger record of format {data['format']}, newer than this "
                        f"taplab's {FORMAT}: update taplab")
    if data["pack"] < 1:
        raise DataError(f"{where}: pack {data['pack']} (packs count from 1)")
    if "file" not in data["arrays"]:
        raise DataError(f"{where}: ledger record's 'arrays' has no 'file'")
    bad = next((i for i, t in enumerate(data["taps"]) if not isinstance(t, dict)), None)
    if bad is not None:
        raise DataError(f"{where}: ledger record's taps[{bad}] is {data['taps'][bad]!r}, not "
                        "an object of the tap's columns")
    for key in ("beta", "alpha", "tau", "controls"):
        if key in data["fit"] and not isinstance(data["fit"][key], dict | type(None)):
            raise DataError(f"{where}: ledger record's fit.{key} is {data['fit'][key]!r}, "
                            "not an object")
    return data


def read_records(root: Path, campaign: str) -> list[Record]:
    """Every record of ``campaign`` in the ledger at ``root``, by cell, pack and file name.

    Raises
    ------
    DataError
        For a file of the ledger that is not a record (names it; exit 2).
    """
    base = Path(root) / campaign
    out = []
    for path in sorted(base.glob("*/pack=*.json")):
        if not _NAME.match(path.name):
            raise DataError(f"{path}: not a ledger record's name (pack=K.DECKS[.DIGEST].json)")
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise DataError(f"{path}: a ledger record that does not parse ({exc})") from None
        check_record(data, path)
        if data["campaign"] != campaign or data["cell"] != path.parent.name:
            raise DataError(f"{path}: a record of {data['campaign']}/{data['cell']} filed under "
                            f"{campaign}/{path.parent.name}")
        out.append(Record(path, data))
    return out


def read_all(root: Path) -> list[Record]:
    """Every record of every campaign in the ledger (for what is a machine's, not a cell's:
    its speed)."""
    base = Path(root)
    if not base.is_dir():
        return []
    return [r for d in sorted(p for p in base.iterdir() if p.is_dir())
            for r in read_records(base, d.name)]


@dataclass(frozen=True)
class Written:
    """What :func:`write_record` did: ``"new"``, ``"same"`` (an equal record was there) or
    ``"differs"`` (a record of the pack with other physics was there; this one is beside it)."""

    path: Path
    status: str
    other: Path | None = None


def write_record(root: Path, data: dict[str, Any],
                 write_arrays: Callable[[Path], None],
                 arrays: dict[str, np.ndarray]) -> Written:
    """File a record atomically: its arrays, then its JSON.

    Parameters
    ----------
    root
        The ledger.
    data
        The record's JSON content, without ``digest`` and ``arrays`` (set here).
    write_arrays
        Writes the arrays into the (temporary) HDF5 path it is given.
    arrays
        The arrays the digest covers (the same ones ``write_arrays`` writes).
    """
    data = dict(data)
    data["format"] = FORMAT
    data["digest"] = content_digest(data["taps"], arrays)
    cell_dir = Path(root) / data["campaign"] / data["cell"]
    stem = f"pack={data['pack']}.{data['decks_sha256'][:8]}"
    # refused before anything is written: a record readers could not read is never filed
    check_record({**data, "arrays": {"file": f"{stem}.h5"}}, cell_dir / f"{stem}.json")
    # the arrays' name holds their digest: two writers of one pack never replace each other's
    h5 = cell_dir / f"{stem}.{data['digest'][:8]}.h5"
    if not h5.exists():
        with store.atomic_path(h5, exclusive=True) as tmp:
            write_arrays(tmp)
    data["arrays"] = {"file": h5.name, "sha256": _sha256(h5), "bytes": h5.stat().st_size}
    while True:
        same = [p for p in sorted(cell_dir.glob(f"{stem}*.json")) if _digest_of(p) ==
                data["digest"]]
        if same:
            return Written(same[0], "same")
        first = cell_dir / f"{stem}.json"
        target = first if not first.exists() else cell_dir / f"{stem}.{data['digest'][:8]}.json"
        try:
            with store.atomic_path(target, exclusive=True) as tmp:
                tmp.write_text(json.dumps(store.jsonable(data), indent=2) + "\n")
        except FileExistsError:
            continue  # another writer filed this pack meanwhile: compare with it again
        return Written(target, "new" if target == first else "differs",
                       None if target == first else first)


def _digest_of(path: Path) -> str | None:
    try:
        return json.loads(path.read_text()).get("digest")
    except (OSError, ValueError, AttributeError):
        return None


def write_arrays_h5(path: Path, datasets: Iterable[tuple[str, Any, str, str]],
                    attrs: dict[str, Any]) -> None:
    """Write ``(name, array, unit, description)`` datasets and root attributes to ``path``."""
    import h5py

    with h5py.File(path, "w", track_order=True) as h5:
        for key, value in attrs.items():
            h5.attrs[key] = value
        for name, arr, unit, desc in datasets:
            store.put(h5, name, arr, unit, desc)
