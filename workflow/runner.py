"""Run a protocol: stages split into segments, each one LIGGGHTS process from a restart file.

A tap stage is cut into segments of ``restart_every`` taps (``check_every`` for a compaction
with a target). Each segment is its own LIGGGHTS process that starts from the previous
segment's restart file and ends by writing its own; a segment whose ``record.json`` exists is
finished and never recomputed. Because an uninterrupted run goes through exactly the same
restart files as an interrupted and resumed one, the two give identical results on one rank.

After each segment its kept states are parsed into ``states.h5``, and ``run.h5`` (links to the
segments' states plus the per-tap table) and ``summary.json`` are rewritten atomically.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import version as pkg_version
from pathlib import Path
from typing import Any

from taplab.workflow import deck, diskspace, ingest, layout, liggghts, stagecache, store
from taplab.workflow.errors import DataError
from taplab.workflow.mesh import write_cell
from taplab.workflow.packing import Window
from taplab.workflow.protocol import Prepare, Protocol, TapStage
from taplab.workflow.rundir import RunDir

RECORD = "record.json"


@dataclass
class RunOptions:
    """How to run (not what): ranks, binary, what to keep, progress display."""

    np: int = 1
    binary: str | None = None
    keep_dumps: bool = False
    progress: bool = True
    max_segments: int | None = None  # stop after this many new segments (tests, debugging)
    use_cache: bool = True  # reuse finished stages shared with other runs (stagecache)


def file_digest(path: Path) -> dict[str, Any]:
    """Size and SHA-256 of a file, recorded so that a damaged restart is caught before use."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return {"bytes": path.stat().st_size, "sha256": h.hexdigest()}


def read_record(path: Path) -> dict[str, Any]:
    """A segment's record; a damaged one is a :class:`DataError` saying how to recompute it."""
    try:
        return store.read_json(path)
    except ValueError as exc:
        raise DataError(f"{path} is damaged ({exc}): delete {path.parent} to recompute "
                        "that segment") from None


def check_restart(path: Path) -> None:
    """Refuse a missing restart file, or one that differs from what its segment recorded."""
    record = path.parent / RECORD
    fix = f"delete {record} to recompute the segment that writes it"
    if not path.is_file():
        raise DataError(f"restart file {path} is missing: {fix}")
    if not record.exists():
        return
    want = read_record(record).get("restart")
    if want and file_digest(path) != want:
        raise DataError(f"restart file {path} is damaged (its size or checksum differs from "
                        f"when it was written): {fix}")


class _Progress:
    def __init__(self, total: int, enabled: bool):
        self.bar = None
        self.enabled = enabled
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="tap", dynamic_ncols=True, file=sys.stderr,
                            disable=None, smoothing=0.1)
            if self.bar.disable:
                self.bar = None

    def stage(self, text: str) -> None:
        if self.bar is not None:
            self.bar.set_description(text)
        elif self.enabled:
            print(f"taplab: {text}", file=sys.stderr, flush=True)

    def tap(self, n: int = 1) -> None:
        if self.bar is not None:
            self.bar.update(n)

    def note(self, text: str) -> None:
        if self.bar is None and self.enabled:
            print(f"taplab: {text}", file=sys.stderr, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


class Runner:
    """Drives one protocol in one run directory."""

    def __init__(self, proto: Protocol, out: Path, options: RunOptions | None = None,
                 launcher: liggghts.Launcher | None = None):
        self.proto = proto
        self.options = options or RunOptions()
        self.rundir = RunDir(Path(out), proto)
        self.layout = self.rundir.layout
        self.launcher = launcher or liggghts.Launcher.default(self.options.np,
                                                               self.options.binary)
        scene = proto.scene
        lx, ly = scene.cell.window(scene.beads)
        self.window = Window(lx, ly, scene.cell.periodic_x, scene.cell.periodic_y)
        self.dt, self.steps_per_period = scene.timestep()
        self.geometry = deck.geometry(scene, proto.stages[0].insert_phi)
        self._new_segments = 0
        self._volume: float | None = None
        self.records: list[dict[str, Any]] = []
        self.initial: dict[str, Any] = {}
        self.segments: list[Path] = []
        self.timing = {"liggghts_s": 0.0, "ingest_s": 0.0, "wall_s": 0.0}

    # ------------------------------------------------------------------ public
    def run(self) -> dict[str, Any]:
        """Run (or resume, or skip if finished) the whole protocol; return the summary."""
        self.rundir.prepare()
        with self.rundir.locked():
            store.sweep_stale(self.layout.root)
            old = self._read_summary()
            if old and old.get("status") == "complete":
                return old
            diskspace.check(self.proto, self.layout.root, self.options.keep_dumps)
            planned = sum(s.taps for s in self.proto.stages if isinstance(s, TapStage))
            progress = _Progress(planned, self.options.progress)
            try:
                complete = self._run_stages(progress)
            finally:
                progress.close()
            return self._write_outputs("complete" if complete else "partial")

    # ------------------------------------------------------------------ stages
    def _run_stages(self, progress: _Progress) -> bool:
        taps_done = 0
        restart: Path | None = None
        cache = stagecache.cache_root() if self.options.use_cache else None
        for i, st in enumerate(self.proto.stages):
            sdir = self.layout.stage_dir(i, st.kind)
            key = self.proto.stage_hash(i)
            progress.stage(f"{i:02d} {st.kind}")
            if not (sdir / "done").exists() and stagecache.fetch(cache, key, sdir):
                progress.note(f"stage {i} ({st.kind}) reused from the stage cache ({key})")
            done = self._run_stage(i, st, sdir, taps_done, restart, progress)
            if done is None:
                return False
            taps_done, restart = done
            sdir.mkdir(parents=True, exist_ok=True)  # a stage of 0 taps has no segment
            (sdir / "done").write_text(key + "\n")
            stagecache.store(cache, key, sdir)
        return True

    def _run_stage(self, i: int, st: Prepare | TapStage, sdir: Path, taps_done: int,
                   restart: Path | None, progress: _Progress) -> tuple[int, Path] | None:
        """Run (or absorb) one stage; return (taps done so far, last restart) or None."""
        if isinstance(st, Prepare):
            seg = sdir / "seg0000"
            rec = self._segment(seg, lambda: deck.render_prepare(
                self.proto, self.launcher.np), i, st.kind, None, progress)
            if rec is None:
                return None
            self.initial = rec["taps"][0] if rec["taps"] else {}
            return taps_done, seg / "end.restart"
        assert isinstance(st, TapStage) and restart is not None
        targeted = st.kind == "compact" and st.target_phi is not None
        seg_len = st.check_every if targeted else st.restart_every
        kept_p = {taps_done + t for t in st.kept("particles")}
        kept_c = {taps_done + t for t in st.kept("contacts")}
        local, j = 0, 0
        while local < st.taps:
            a, b = local + 1, min(st.taps, local + seg_len)
            ga, gb = taps_done + a, taps_done + b
            seg = sdir / f"seg{j:04d}"
            # The segment's last state is always kept: it carries phi for the compaction
            # test and the stage's end state that a '+pairs' schedule of the next stage needs.
            kp = sorted({t for t in kept_p if ga <= t <= gb} | {gb})
            kc = sorted({t for t in kept_c if ga <= t <= gb}
                        | ({gb} if (b == st.taps or targeted) else set()))
            rel = deck.relpath(restart, seg)
            rec = self._segment(seg, lambda i=i, ga=ga, gb=gb, rel=rel, kp=kp, kc=kc:
                                deck.render_taps(self.proto, i, ga, gb, rel, kp, kc,
                                                 self.launcher.np),
                                i, st.kind, st, progress)
            if rec is None:
                return None
            restart = seg / "end.restart"
            local, j = b, j + 1
            last = rec["taps"][-1]
            if targeted and (last.get("phi_surface") or 0.0) >= st.target_phi:
                progress.note(f"compaction reached phi_surface = {last['phi_surface']:.4f} "
                              f">= {st.target_phi} after {local} taps")
                progress.tap(st.taps - local)
                break
        return taps_done + local, restart

    def _segment(self, seg: Path, render: Callable[[], str], stage_index: int, kind: str,
                 stage: TapStage | None, progress: _Progress,
                 first_tap: int | None = None) -> dict[str, Any] | None:
        record_path = seg / RECORD
        if record_path.exists():
            rec = read_record(record_path)
            self._absorb(seg, rec)
            progress.tap(len([t for t in rec["taps"] if t["index"] > 0]))
            return rec
        if self.options.max_segments is not None and \
                self._new_segments >= self.options.max_segments:
            return None
        self._clean(seg)
        deck_text = render()
        restart = re.search(r"^read_restart\s+(\S+)", deck_text, re.M)
        if restart:
            check_restart((seg / restart.group(1)).resolve())
        (seg / "deck.in").write_text(deck_text)
        write_cell(self.proto.scene, self.geometry.wall_height, seg / "cell.stl")
        (seg / deck.DUMP_DIR).mkdir(exist_ok=True)
        t0 = time.perf_counter()
        result = liggghts.run_deck(self.launcher, seg / "deck.in",
                                   on_mark=lambda _line: progress.tap(1) if stage else None,
                                   stage=f"{stage_index:02d}-{kind}", tap=first_tap)
        t1 = time.perf_counter()
        facts = ingest.ingest_segment(seg, self.window, kind, self.dt,
                                      keep_dumps=self.options.keep_dumps)
        t2 = time.perf_counter()
        taps = [self._tap_record(liggghts.parse_tap_mark(m), kind, stage_index, stage, facts)
                for m in result.marks if m.startswith(liggghts.MARK + "tap ")]
        rec = {"taps": taps, "liggghts_s": t1 - t0, "ingest_s": t2 - t1,
               "np": self.launcher.np, "states": os.path.exists(seg / "states.h5"),
               "restart": file_digest(seg / "end.restart")}
        store.write_json_atomic(record_path, rec)
        self._new_segments += 1
        self._absorb(seg, rec)
        self._write_outputs("running")
        return rec

    @staticmethod
    def _clean(seg: Path) -> None:
        """Remove what an interrupted attempt at this segment left behind."""
        if seg.exists():
            shutil.rmtree(seg)
        seg.mkdir(parents=True)

    def _absorb(self, seg: Path, rec: dict[str, Any]) -> None:
        self.segments.append(seg)
        self.records.extend(t for t in rec["taps"] if t["index"] > 0)
        self.timing["liggghts_s"] += rec["liggghts_s"]
        self.timing["ingest_s"] += rec["ingest_s"]

    def _tap_record(self, mark: dict[str, float], kind: str, stage_index: int,
                    stage: TapStage | None, facts: dict[int, dict[str, Any]]) -> dict[str, Any]:
        tap = int(mark["tap"])
        f = facts.get(tap, {})
        vib = self.proto.scene.vibration
        amp = stage.amplitude_m if stage else 0.0
        bead_volume = self._bead_volume()
        return {
            "index": tap, "stage": kind, "stage_index": stage_index,
            "amplitude_m": amp, "gamma": vib.gamma(amp) if stage else 0.0,
            "steps": int(mark["step"]), "kinetic_energy_J": mark["ke"],
            "wall_load_N": -mark["fwz"], "cell_z_m": mark["zcell"],
            "phi_surface": f.get("phi_surface"), "phi_bulk": f.get("phi_bulk"),
            "phi_com": ingest.phi_from_com(mark["zcm"], bead_volume, self.window)
            if bead_volume else None,
            "sliding_fraction": None,
            "kept_particles": bool(f.get("kept_particles")),
            "kept_contacts": bool(f.get("kept_contacts")),
        }

    def _bead_volume(self) -> float | None:
        if self._volume is not None:
            return self._volume
        h5 = self.layout.stage_dir(0, "prepare") / "seg0000" / "states.h5"
        if not h5.exists():
            return None
        import h5py
        import numpy as np

        with h5py.File(h5, "r") as f:
            r = f[layout.state_key(0)]["particles/radius"][()]
        self._volume = float(np.sum(4.0 / 3.0 * np.pi * r**3))
        return self._volume

    # ------------------------------------------------------------------ outputs
    def _read_summary(self) -> dict[str, Any] | None:
        if self.layout.summary.exists():
            try:
                return store.read_json(self.layout.summary)
            except ValueError:
                return None  # derived from the segment records: rebuilt by the run
        return None

    def _write_outputs(self, status: str) -> dict[str, Any]:
        import h5py
        from taplab.workflow.results import taps_table

        records = sorted({t["index"]: t for t in self.records}.values(),
                         key=lambda t: t["index"])
        summary = self._summary(status, records)
        with store.atomic_path(self.layout.h5) as tmp, h5py.File(tmp, "w") as h5:
            h5.attrs["taplab_version"] = summary["taplab_version"]
            h5.attrs["liggghts_version"] = summary["liggghts_version"]
            h5.attrs["run_hash"] = self.proto.run_hash()
            h5.attrs["params_json"] = self.layout.params.read_text()
            taps_table(h5.require_group("taps"), records)
            states = h5.require_group("states")
            for seg in dict.fromkeys(self.segments):
                sh5 = seg / "states.h5"
                if not sh5.exists():
                    continue
                rel = os.path.relpath(sh5, self.layout.root)
                with h5py.File(sh5, "r") as src:
                    for key in src.get("states", {}):
                        states[key] = h5py.ExternalLink(rel, f"/states/{key}")
        store.write_json_atomic(self.layout.summary, summary)
        return summary

    def _summary(self, status: str, records: list[dict[str, Any]]) -> dict[str, Any]:
        scene = self.proto.scene
        try:
            tver = pkg_version("taplab")
        except Exception:  # pragma: no cover
            tver = "unknown"
        stages = []
        for i, st in enumerate(self.proto.stages):
            mine = [t for t in records if t["stage_index"] == i]
            entry: dict[str, Any] = {"index": i, "kind": st.kind, "taps": len(mine)}
            if isinstance(st, TapStage):
                entry.update(amplitude_m=st.amplitude_m,
                             gamma=scene.vibration.gamma(st.amplitude_m))
                if st.target_phi is not None:
                    entry["target_phi"] = st.target_phi
                    last = mine[-1]["phi_surface"] if mine else None
                    entry["target_reached"] = bool(last is not None and last >= st.target_phi)
            if mine:
                entry["phi_surface_end"] = mine[-1]["phi_surface"]
                entry["phi_bulk_end"] = mine[-1]["phi_bulk"]
            stages.append(entry)
        total = self.timing["liggghts_s"] + self.timing["ingest_s"]
        return {
            "protocol": self.proto.name, "run_hash": self.proto.run_hash(), "status": status,
            "n_particles": scene.cell.count(scene.beads),
            "wall_time_s": total, "liggghts_time_s": self.timing["liggghts_s"],
            "workflow_time_s": self.timing["ingest_s"],
            "liggghts_version": self.launcher.version, "taplab_version": tver,
            "np": self.launcher.np, "timestep_s": self.dt,
            "steps_per_period": self.steps_per_period,
            "clock": "taps", "stages": stages,
            "initial": {k: self.initial.get(k) for k in ("phi_surface", "phi_bulk", "phi_com",
                                                          "wall_load_N", "kinetic_energy_J")},
            "taps": records,
        }


def run(proto: Protocol, out: Path, options: RunOptions | None = None) -> dict[str, Any]:
    """Run ``proto`` in ``out`` (resuming whatever is finished); return the summary."""
    return Runner(proto, out, options).run()
