"""Run a protocol: stages split into segments, each one LIGGGHTS process from a restart file.

A tap stage is cut into segments of ``restart_every`` taps (``check_every`` for a compaction
with a target). Each segment is its own LIGGGHTS process that starts from the previous
segment's restart file and ends by writing its own; a segment whose ``record.json`` exists is
finished and never recomputed. Because an uninterrupted run goes through exactly the same
restart files as an interrupted and resumed one, the two give identical results on one rank.

After each segment its kept states are parsed into ``states.h5``, and ``run.h5`` (links to the
segments' states plus the per-tap table) and ``summary.json`` are rewritten atomically
(:mod:`taplab.workflow.derived`). A finished run whose ``run.h5`` or ``summary.json`` is missing
or damaged gets them rebuilt from its segments, without LIGGGHTS.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import os
import re
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from taplab.workflow import (
    deck,
    derived,
    diskspace,
    ingest,
    layout,
    liggghts,
    provenance,
    schedule,
    stagecache,
    store,
)
from taplab.workflow import replicas as rep
from taplab.workflow.derived import DONE, RECORD, read_record
from taplab.workflow.errors import DataError, InputError
from taplab.workflow.layout import SUMMARY
from taplab.workflow.mesh import write_cell
from taplab.workflow.packing import Window
from taplab.workflow.progress import TapBar
from taplab.workflow.protocol import (
    Prepare,
    Protocol,
    TapStage,
    digest,
    read_variants,
    stage_scene,
    stage_timestep,
)
from taplab.workflow.rundir import RunDir


@dataclass
class RunOptions:
    """How to run (not what): ranks, binary, what to keep, progress display."""

    np: int = 1
    binary: str | None = None
    keep_dumps: bool = False
    progress: bool = True
    max_segments: int | None = None  # stop after this many new segments (tests, debugging)
    use_cache: bool = True  # reuse finished stages shared with other runs (stagecache)
    on_tap: Callable[[int], None] | None = None  # told of every tap done (a shared display)
    on_note: Callable[[str], None] | None = None  # told what the run says (a shared display)


def file_digest(path: Path) -> dict[str, Any]:
    """Size and SHA-256 of a file, recorded so that a damaged restart is caught before use."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return {"bytes": path.stat().st_size, "sha256": h.hexdigest()}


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
    """One run's :class:`~taplab.workflow.progress.TapBar`; ``on_tap`` and ``on_note`` also
    tell a set's display (the run's own is then off, :func:`run`)."""

    def __init__(self, total: int, enabled: bool,
                 on_tap: Callable[[int], None] | None = None,
                 on_note: Callable[[str], None] | None = None):
        self.bar = TapBar(total, enabled)
        self.on_tap = on_tap
        self.on_note = on_note

    def stage(self, text: str) -> None:
        self.bar.describe(text)

    def tap(self, n: int = 1) -> None:
        self.bar.update(n)
        if self.on_tap is not None and n:
            self.on_tap(n)

    def note(self, text: str) -> None:
        if self.on_note is not None:
            self.on_note(text)
        else:
            self.bar.write(text)

    def close(self) -> None:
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
        self.geometry = deck.geometry(scene, proto.stages[0].insert_phi)
        self._new_segments = 0
        self._volume: float | None = None
        self.done = derived.Segments()

    # ------------------------------------------------------------------ public
    def run(self) -> dict[str, Any]:
        """Run (or resume, or skip if finished) the whole protocol; return the summary.

        A finished run is answered from its summary without writing anything; if its
        ``run.h5`` or ``summary.json`` is missing or damaged, those are rebuilt from the
        segments first.
        """
        self.rundir.prepare()
        with self.rundir.locked():
            store.sweep_stale(self.layout.root)
            old = self._read_summary()
            if derived.finished(self.layout, self.proto):
                broken = derived.damaged(self.layout)
                if old is None or old.get("status") != "complete":
                    broken.add(SUMMARY)  # killed between the last stage and its summary
                if not broken:
                    return old
                rebuilt = derived.rebuild(self.layout, self.proto, broken,
                                          self.launcher.version, self.launcher.np)
                return rebuilt if SUMMARY in broken else old
            diskspace.check(self.proto, self.layout.root, self.options.keep_dumps)
            planned = sum(s.taps for s in self.proto.stages if isinstance(s, TapStage))
            progress = _Progress(planned, self.options.progress, self.options.on_tap,
                                 self.options.on_note)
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
            fresh = not (sdir / DONE).exists()
            # runs side by side that share this stage compute it once: the others wait, fetch
            held = (stagecache.claim(cache, key, lambda i=i, st=st: progress.note(
                f"stage {i} ({st.kind}): another run is computing it; waiting for it"))
                if fresh else contextlib.nullcontext())
            with held:
                if fresh and stagecache.fetch(cache, key, sdir):
                    progress.note(f"stage {i} ({st.kind}) reused from the stage cache ({key})")
                done = self._run_stage(i, st, sdir, taps_done, restart, progress)
                if done is None:
                    return False
                taps_done, restart = done
                sdir.mkdir(parents=True, exist_ok=True)  # a stage of 0 taps has no segment
                (sdir / DONE).write_text(key + "\n")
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
            return taps_done, seg / "end.restart"
        assert isinstance(st, TapStage) and restart is not None
        seg_len = st.segment_taps
        quiet_energy = self.proto.scene.quiet_energy()
        in_a_row = 0  # taps of this stage in a row, up to the last, that ended quiet
        local, j = 0, 0
        while local < st.taps:
            a, b = local + 1, min(st.taps, local + seg_len)
            ga, gb = taps_done + a, taps_done + b
            seg = sdir / f"seg{j:04d}"
            kp, kc = schedule.segment_kept(st, taps_done, a, b)
            rel = deck.relpath(restart, seg)
            rec = self._segment(seg, lambda i=i, ga=ga, gb=gb, rel=rel, kp=kp, kc=kc, j=j:
                                deck.render_taps(self.proto, i, ga, gb, rel, kp, kc,
                                                 self.launcher.np, first_segment=j == 0),
                                i, st.kind, st, progress)
            if rec is None:
                return None
            restart = seg / "end.restart"
            local, j = b, j + 1
            last = rec["taps"][-1]
            if st.target_phi is not None and (last.get("phi_surface") or 0.0) >= st.target_phi:
                progress.note(f"compaction reached phi_surface = {last['phi_surface']:.4f} "
                              f">= {st.target_phi} after {local} taps")
                progress.tap(st.taps - local)
                break
            for t in rec["taps"]:
                in_a_row = in_a_row + 1 if derived.is_quiet(t["kinetic_energy_J"],
                                                            quiet_energy) else 0
            if st.until_quiet is not None and in_a_row >= st.until_quiet:
                progress.note(f"stage {i} ({st.kind}): the pile was at rest after "
                              f"{in_a_row} taps in a row; rested {local} taps")
                progress.tap(st.taps - local)
                break
        return taps_done + local, restart

    def _segment(self, seg: Path, render: Callable[[], str], stage_index: int, kind: str,
                 stage: TapStage | None, progress: _Progress,
                 first_tap: int | None = None) -> dict[str, Any] | None:
        record_path = seg / RECORD
        if record_path.exists():
            rec = read_record(record_path)
            self.done.add(seg, rec, prepare=stage is None)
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
        dt = stage_timestep(self.proto, stage_index)[0]
        facts = ingest.ingest_segment(seg, self.window, kind, dt,
                                      keep_dumps=self.options.keep_dumps)
        t2 = time.perf_counter()
        taps = [self._tap_record(liggghts.parse_tap_mark(m), kind, stage_index, stage, facts)
                for m in result.marks if m.startswith(liggghts.MARK + "tap ")]
        rec = {"taps": taps, "liggghts_s": t1 - t0, "ingest_s": t2 - t1,
               "np": self.launcher.np, "states": os.path.exists(seg / "states.h5"),
               "restart": file_digest(seg / "end.restart"), "commit": provenance.RUNNING}
        resettle = liggghts.parse_resettle_mark(result.marks)
        # None: this segment did not re-settle (a record without the key predates it)
        rec["resettle"] = None if resettle is None else {"stage_index": stage_index, **resettle}
        if resettle is not None:
            if not derived.is_quiet(resettle["kinetic_energy_J"],
                                    self.proto.scene.quiet_energy()):
                progress.note(f"stage {stage_index} ({kind}): the re-settle after the modulus "
                              f"ramp ended at its cap ({resettle['checks']} checks) with the "
                              "pile still moving")
        store.write_json_atomic(record_path, rec)
        self._new_segments += 1
        self.done.add(seg, rec, prepare=stage is None)
        self._write_outputs("running")
        return rec

    @staticmethod
    def _clean(seg: Path) -> None:
        """Remove what an interrupted attempt at this segment left behind."""
        if seg.exists():
            shutil.rmtree(seg)
        seg.mkdir(parents=True)

    def _tap_record(self, mark: dict[str, float], kind: str, stage_index: int,
                    stage: TapStage | None, facts: dict[int, dict[str, Any]]) -> dict[str, Any]:
        tap = int(mark["tap"])
        f = facts.get(tap, {})
        vib = stage_scene(self.proto, stage_index).vibration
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
            "loaded_beads": int(mark["nlid"]) if "nlid" in mark else None,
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
        return derived.write_outputs(self.layout, self.proto, self.done, status,
                                     self.launcher.version, self.launcher.np)


def run(proto: Protocol, out: Path, options: RunOptions | None = None) -> dict[str, Any]:
    """Run ``proto`` in ``out`` (resuming whatever is finished); return the summary."""
    return Runner(proto, out, options).run()


def default_out(name: str, hashes: list[str]) -> Path:
    """``runs/NAME-HASH``: the run directory of a protocol (of a sweep: of all its variants)."""
    key = hashes[0] if len(hashes) == 1 else digest(hashes)
    return Path("runs") / f"{name}-{key[:8]}"


def run_file(name_or_path: str, out: Path | None = None, options: RunOptions | None = None,
             replicas: int = 1, jobs: int | None = None, only: int | None = None,
             force_jobs: bool = False, member: str | None = None
             ) -> list[tuple[Path, dict[str, Any]]]:
    """Run a protocol file (or shipped protocol): every variant of its sweep in ``OUT/LABEL``,
    and with ``replicas > 1`` every replica of each in ``.../replica=K``.

    Parameters
    ----------
    name_or_path
        A ``.toml`` file or the name of a shipped protocol.
    out
        The run directory (of a sweep or a replica set: the directory of its members);
        default :func:`default_out`.
    options
        How to run each member (ranks, binary, dumps, progress display).
    replicas
        Independent packs of each protocol (:mod:`taplab.workflow.replicas`).
    jobs
        Members run at a time; default: as many as the cores hold at ``options.np`` ranks,
        and never more than the members. Members that share a stage compute it once (the
        first claims it, :func:`~taplab.workflow.stagecache.claim`; the others wait for it).
    only
        Run only replica ``only`` of each set (one task of a job array).
    member
        Run only the sweep member of this label (``taps=20``); the run directory is the one
        of the whole sweep, so members run apart (tasks of a job array) land together.
    force_jobs
        Allow ``jobs x np`` above the number of cores.

    Returns
    -------
    list
        ``(directory, summary)`` of every member run, in sweep then replica order.
    """
    options = options or RunOptions()
    if only is not None and not 1 <= only <= replicas:
        raise InputError("--replica", only, f"an integer in [1, {replicas}] "
                         f"(--replicas {replicas})")
    found = read_variants(name_or_path)
    base_name = found[0][1].name.split("[")[0]
    members = [(label, proto, rep.members(proto, replicas) if replicas > 1 else None)
               for label, proto in found]
    hashes = [p.run_hash() for _, proto, reps in members
              for p in ([q for _, q in reps] if reps else [proto])]
    out = out or default_out(base_name, hashes)
    if member is not None:
        labels = [label for label, _, _ in members]
        if member not in labels:
            raise InputError("--member", member, "a label of the protocol's sweep: "
                             + (", ".join(labels) if labels != [""] else "it has no sweep"))
        members = [m for m in members if m[0] == member]
    runs: list[tuple[Path, Protocol]] = []
    manifests: list[tuple[Path, Protocol]] = []
    for label, proto, reps in members:
        target = out / label if label else out
        if reps is None:
            runs.append((target, proto))
            continue
        manifests.append((target, proto))
        runs.extend((target / rlabel, rproto) for k, (rlabel, rproto) in enumerate(reps, 1)
                    if only is None or only == k)
    cores = rep.usable_cores()
    jobs = jobs if jobs is not None else max(1, min(len(runs), cores // options.np))
    rep.check_jobs(jobs, options.np, force_jobs, cores)
    diskspace.check_set(runs, options.keep_dumps, jobs=jobs)
    for target, proto in manifests:  # written once every option is known to be valid
        rep.write_manifest(target, proto, replicas)
    shared = jobs > 1 or len(runs) > 1

    def run_one(proto: Protocol, target: Path, on_tap: Callable[[int], None],
                on_note: Callable[[str], None]) -> dict:
        name = str(target.relative_to(out)) if target != out else target.name
        opts = dataclasses.replace(options, progress=options.progress and not shared,
                                   on_tap=on_tap,
                                   on_note=(lambda text: on_note(f"{name}: {text}"))
                                   if shared else None)
        return Runner(proto, target, opts).run()

    summaries = rep.run_set(runs, run_one, jobs, progress=options.progress and shared)
    return [(target, s) for (target, _), s in zip(runs, summaries, strict=True)]
