"""``run.h5`` and ``summary.json``: derived from the segments, written in one place.

What a run computed lives in its segments, ``stages/NN-kind/segNNNN/``: ``record.json`` (the
per-tap records LIGGGHTS printed, timings, the restart's digest) and ``states.h5`` (the kept
rest states). ``run.h5`` (the per-tap table and links to the segments' states) and
``summary.json`` (the same table and headline numbers) are derived from them, so a missing or
damaged one is rebuilt from the segments, without LIGGGHTS. The runner writes them after each
segment through :func:`write_outputs`; :func:`rebuild` does the same from the segments found
on disk.

A rebuilt ``run.h5`` has no ``/analysis`` or ``/fit`` group and a rebuilt ``summary.json`` no
yield fractions: ``taplab analyze`` and ``taplab fit`` write those, and are rerun.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from importlib.metadata import version as pkg_version
from pathlib import Path
from typing import Any

from taplab.workflow import liggghts, store
from taplab.workflow.errors import DataError
from taplab.workflow.layout import H5, PARAMS, STATES, SUMMARY, RunLayout
from taplab.workflow.protocol import Protocol, TapStage, from_dict, stage_scene, stage_timestep
from taplab.workflow.results import taps_table

#: A finished segment's record.
RECORD = "record.json"
#: Written into a stage's directory once all its segments are finished.
DONE = "done"


def read_record(path: Path) -> dict[str, Any]:
    """A segment's record; a damaged one is a :class:`DataError` saying how to recompute it."""
    try:
        return store.read_json(path)
    except ValueError as exc:
        raise DataError(f"{path} is damaged ({exc}): delete {path.parent} to recompute "
                        "that segment") from None


@dataclass
class Segments:
    """The finished segments of a run, in protocol order, and what their records add up to.

    Attributes
    ----------
    paths
        Segment directories in the order they were run.
    records
        Per-tap records of every tap (index > 0), in that order.
    initial
        The record of the prepared pack (tap 0), empty before the preparation finished.
    liggghts_s, ingest_s
        Time spent in LIGGGHTS and in parsing its output, summed over the segments.
    np
        MPI ranks of the last segment (``None`` before the first).
    """

    paths: list[Path] = field(default_factory=list)
    records: list[dict[str, Any]] = field(default_factory=list)
    initial: dict[str, Any] = field(default_factory=dict)
    liggghts_s: float = 0.0
    ingest_s: float = 0.0
    np: int | None = None
    resettles: dict[int, dict[str, Any]] = field(default_factory=dict)
    first_segments: set[int] = field(default_factory=set)

    def add(self, seg: Path, rec: dict[str, Any], prepare: bool = False) -> None:
        """Count one finished segment and its record (``prepare``: the preparation's)."""
        self.paths.append(seg)
        resettle = rec["resettle"] if "resettle" in rec else _resettle_from_log(seg, rec)
        if resettle is not None:
            self.resettles[int(resettle["stage_index"])] = resettle
        if seg.name == "seg0000" and rec.get("taps"):
            self.first_segments.add(int(rec["taps"][0].get("stage_index", -1)))
        self.records.extend(t for t in rec["taps"] if t["index"] > 0)
        self.liggghts_s += rec["liggghts_s"]
        self.ingest_s += rec["ingest_s"]
        self.np = rec.get("np", self.np)
        if prepare:
            self.initial = rec["taps"][0] if rec["taps"] else {}


def _resettle_from_log(seg: Path, rec: dict[str, Any]) -> dict[str, Any] | None:
    """The re-settle of a record written before records held it, from the segment's log.

    Only a stage's first segment re-settles; its log holds the deck's printed line.
    """
    log = seg / "log.liggghts"
    if seg.name != "seg0000" or not rec.get("taps") or not log.is_file():
        return None
    with open(log, errors="replace") as fh:
        marks = [ln for ln in fh if ln.startswith(liggghts.MARK + "resettled")]
    found = liggghts.parse_resettle_mark(marks)
    return None if found is None else {"stage_index": rec["taps"][0].get("stage_index"),
                                       **found}


def resettle_entry(found: dict[str, Any] | None) -> dict[str, Any] | None:
    """A stage entry's ``resettle``: the checks the re-settle took and its final energy."""
    return None if found is None else {k: found[k] for k in ("checks", "kinetic_energy_J")}


def fill_resettles(summary: dict[str, Any], layout: RunLayout, proto: Protocol) -> None:
    """Give the stage entries of a summary written before they held it their ``resettle``.

    Only stages whose first segment is on disk get one: without it, whether the stage
    re-settled is unknown and the key stays absent.
    """
    segs = collect(layout, proto)
    for entry in summary.get("stages") or []:
        i = entry.get("index")
        if entry.get("kind") != "prepare" and "resettle" not in entry \
                and i in segs.first_segments:
            entry["resettle"] = resettle_entry(segs.resettles.get(i))


def protocol_of(params: dict[str, Any], source: str | None = None) -> Protocol:
    """The protocol of a run from its ``params.json`` (name and canonical inputs)."""
    inputs = params.get("inputs") if isinstance(params, dict) else None
    if not isinstance(inputs, dict):
        raise DataError(f"{source or PARAMS}: no 'inputs' table, so the protocol of this "
                        "run is unknown")
    return from_dict({"name": params.get("name", "unnamed"),
                      "description": params.get("description", ""), **inputs}, source)


def finished(layout: RunLayout, proto: Protocol) -> bool:
    """Whether every stage of ``proto`` is marked done in the run directory."""
    return all((layout.stage_dir(i, st.kind) / DONE).exists()
               for i, st in enumerate(proto.stages))


def collect(layout: RunLayout, proto: Protocol) -> Segments:
    """The finished segments on disk, stage by stage, as the runner absorbs them."""
    found = Segments()
    for i, st in enumerate(proto.stages):
        sdir = layout.stage_dir(i, st.kind)
        if not sdir.is_dir():
            break
        for seg in sorted(p for p in sdir.iterdir() if p.name.startswith("seg")):
            record = seg / RECORD
            if not record.exists():
                break  # an unfinished segment: nothing after it was run
            found.add(seg, read_record(record), prepare=not isinstance(st, TapStage))
        if not (sdir / DONE).exists():
            break
    return found


def damaged(layout: RunLayout) -> set[str]:
    """Names of the derived files (``run.h5``, ``summary.json``) missing or unreadable.

    Reading only: a healthy run directory is left untouched (no time stamp changes).
    """
    import h5py

    out = set()
    try:
        with h5py.File(layout.h5, "r") as h5:
            if "taps" not in h5 or "states" not in h5:
                out.add(H5)
    except (OSError, KeyError):
        out.add(H5)
    try:
        summary = store.read_json(layout.summary)
        if not isinstance(summary, dict) or not isinstance(summary.get("taps"), list):
            out.add(SUMMARY)
    except (OSError, ValueError):
        out.add(SUMMARY)
    return out


def version_from_logs(segs: Segments) -> str:
    """The LIGGGHTS version of the first segment log that names it, else ``"unknown"``."""
    for seg in segs.paths:
        found = liggghts.version_in_log(seg / "log.liggghts")
        if found:
            return found
    return "unknown"


def is_quiet(kinetic_energy_J: float | None, quiet_energy: float) -> bool | None:
    """Whether the pile came to rest before the relaxation cap: the deck's own test, its final
    kinetic energy below the quiet threshold (:meth:`~taplab.workflow.scene.Scene.
    quiet_energy`). ``None`` without a kinetic energy."""
    return None if kinetic_energy_J is None else bool(kinetic_energy_J < quiet_energy)


def mark_quiet(records: list[dict[str, Any]], quiet_energy: float) -> None:
    """Set each record's ``quiet`` (:func:`is_quiet` of its ``kinetic_energy_J``)."""
    for t in records:
        t["quiet"] = is_quiet(t.get("kinetic_energy_J"), quiet_energy)


def mark_quiet_summary(summary: dict[str, Any], quiet_energy: float) -> None:
    """:func:`mark_quiet` on a summary's taps, and each stage entry's ``taps_not_quiet``."""
    taps = summary.get("taps") or []
    mark_quiet(taps, quiet_energy)
    if summary.get("initial"):  # the prepared pack: the preparation ends with the same test
        mark_quiet([summary["initial"]], quiet_energy)
    for entry in summary.get("stages") or []:
        if entry.get("resettle"):  # the re-settle after a modulus ramp: the same test
            mark_quiet([entry["resettle"]], quiet_energy)
        mine = [t for t in taps if t.get("stage_index") == entry.get("index")]
        if mine:
            # a tap ended by the relaxation cap leaves a moving pile: a restless pack
            entry["taps_not_quiet"] = sum(1 for t in mine if t["quiet"] is False)


def summary_of(layout: RunLayout, proto: Protocol, segs: Segments, status: str,
               liggghts_version: str, np: int) -> dict[str, Any]:
    """The content of ``summary.json``."""
    scene = proto.scene
    try:
        tver = pkg_version("taplab")
    except Exception:  # pragma: no cover
        tver = "unknown"
    records = sorted({t["index"]: t for t in segs.records}.values(), key=lambda t: t["index"])
    stages = []
    for i, st in enumerate(proto.stages):
        mine = [t for t in records if t["stage_index"] == i]
        entry: dict[str, Any] = {"index": i, "kind": st.kind, "taps": len(mine)}
        if isinstance(st, TapStage):
            own = stage_scene(proto, i)
            dt_i, _ = stage_timestep(proto, i)
            entry.update(amplitude_m=st.amplitude_m,
                         gamma=own.vibration.gamma(st.amplitude_m),
                         timestep_s=dt_i, cycles=own.vibration.cycles)
            if st.target_phi is not None:
                entry["target_phi"] = st.target_phi
                last = mine[-1]["phi_surface"] if mine else None
                entry["target_reached"] = bool(last is not None and last >= st.target_phi)
            if st.until_quiet is not None:
                entry["until_quiet"] = st.until_quiet
                ke = [t["kinetic_energy_J"] for t in mine[-st.until_quiet:]]
                entry["rested"] = bool(len(ke) == st.until_quiet and all(
                    is_quiet(e, scene.quiet_energy()) for e in ke))
        if isinstance(st, TapStage) and i in segs.first_segments:
            # None: the stage's modulus is the previous stage's (no ramp, no re-settle)
            entry["resettle"] = resettle_entry(segs.resettles.get(i))
        if mine:
            entry["phi_surface_end"] = mine[-1]["phi_surface"]
            entry["phi_bulk_end"] = mine[-1]["phi_bulk"]
        stages.append(entry)
    dt, steps_per_period = scene.timestep()
    summary = {
        "protocol": proto.name, "run_hash": proto.run_hash(), "status": status,
        "n_particles": scene.cell.count(scene.beads),
        "wall_time_s": segs.liggghts_s + segs.ingest_s, "liggghts_time_s": segs.liggghts_s,
        "workflow_time_s": segs.ingest_s,
        "liggghts_version": liggghts_version, "taplab_version": tver,
        "np": np, "timestep_s": dt, "steps_per_period": steps_per_period,
        "clock": "taps", "stages": stages,
        "initial": {k: segs.initial.get(k) for k in ("phi_surface", "phi_bulk", "phi_com",
                                                      "wall_load_N", "kinetic_energy_J",
                                                      "loaded_beads")},
        "taps": records,
    }
    mark_quiet_summary(summary, scene.quiet_energy())
    return summary


def write_h5(layout: RunLayout, proto: Protocol, segs: Segments,
             summary: dict[str, Any]) -> None:
    """Write ``run.h5`` atomically: root attributes, ``/taps``, links to every kept state."""
    import h5py

    with store.atomic_path(layout.h5) as tmp, h5py.File(tmp, "w") as h5:
        h5.attrs["taplab_version"] = summary["taplab_version"]
        h5.attrs["liggghts_version"] = summary["liggghts_version"]
        h5.attrs["run_hash"] = proto.run_hash()
        h5.attrs["params_json"] = layout.params.read_text()
        taps_table(h5.require_group("taps"), summary["taps"])
        states = h5.require_group(STATES)
        for seg in dict.fromkeys(segs.paths):
            sh5 = seg / "states.h5"
            if not sh5.exists():
                continue
            rel = os.path.relpath(sh5, layout.root)
            with h5py.File(sh5, "r") as src:
                for key in src.get("states", {}):
                    states[key] = h5py.ExternalLink(rel, f"/{STATES}/{key}")


def write_outputs(layout: RunLayout, proto: Protocol, segs: Segments, status: str,
                  liggghts_version: str, np: int,
                  which: frozenset[str] = frozenset((H5, SUMMARY))) -> dict[str, Any]:
    """Rewrite ``run.h5`` and ``summary.json`` (those named in ``which``); return the summary.

    ``run.h5`` is written first: a kill between the two leaves a summary one segment behind,
    never ahead.
    """
    summary = summary_of(layout, proto, segs, status, liggghts_version, np)
    if H5 in which:
        write_h5(layout, proto, segs, summary)
    if SUMMARY in which:
        store.write_json_atomic(layout.summary, summary)
    return summary


def rebuild(layout: RunLayout, proto: Protocol, which: set[str] | frozenset[str],
            liggghts_version: str | None = None, np: int | None = None) -> dict[str, Any]:
    """Rebuild the derived files named in ``which`` from the segments on disk.

    Parameters
    ----------
    layout, proto
        The run directory and its protocol.
    which
        Subset of ``{"run.h5", "summary.json"}``.
    liggghts_version, np
        Recorded in the summary; default the old summary's if readable, else the segments'
        (the version from their logs, the ranks of the last one).

    Returns
    -------
    dict
        The summary the segments give (written only if ``summary.json`` was in ``which``).
    """
    segs = collect(layout, proto)
    if not segs.paths:
        raise DataError(f"{layout.root}: no finished segment under stages/ to rebuild "
                        f"{' and '.join(sorted(which))} from; run the protocol first")
    old: dict[str, Any] = {}
    if SUMMARY not in which:
        try:
            old = store.read_json(layout.summary)
        except (OSError, ValueError):
            old = {}
    version = liggghts_version or old.get("liggghts_version") or version_from_logs(segs)
    ranks = np or old.get("np") or segs.np or 1
    status = "complete" if finished(layout, proto) else "partial"
    return write_outputs(layout, proto, segs, status, version, int(ranks), frozenset(which))
