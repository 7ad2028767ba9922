"""A campaign pack's record: what must outlive its run directory, built from it.

:func:`record_pack` analyses and fits a finished run (``taplab analyze``, ``taplab fit``
without figures) and files its record in the ledger (:func:`taplab.workflow.ledger.
write_record`). The record's JSON holds the run's identity (the protocol's stage keys, the
decks' digests, the commit, LIGGGHTS' version, the machine and its speed), its costs, its
per-tap table, the controls' verdict and its whole ``fit.json``; its HDF5 file holds:

``speckle/``  the synthetic MSDWS of the shipped probe (``tw``, ``lag``, ``g``, ``g_err``,
              ``X``, ``X_err``, ``msd``, ``n_particles``): a cell's pooled probe is made of
              these without any run directory
``rest_states/`` the rest states that probe read (``t_w``, ``tap``, ``ids``, ``radius``, the
              first state's ``reference_position`` in float64 and every state's
              ``displacement`` from it in float32, ``box``): another probe or other optics
              can be computed again from them (:func:`taplab.analysis.pipeline.campaign_packs.
              speckle_again`). float32 keeps a displacement to 6e-8 of itself, far below the
              0.1 nm that moves g.
"""

from __future__ import annotations

import dataclasses
import json
import platform
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import aging
from taplab.analysis.pipeline import readers
from taplab.analysis.pipeline.analyze import analyze_run
from taplab.analysis.pipeline.fit import FitOptions, fit_and_analyse
from taplab.workflow import campaign as cp
from taplab.workflow import ledger, provenance, store
from taplab.workflow.derived import RECORD
from taplab.workflow.errors import DataError, InputError
from taplab.workflow.protocol import Protocol
from taplab.workflow.rundata import RunData

#: Per-tap columns a record keeps (summary.json's names).
TAP_KEYS = ("index", "stage", "stage_index", "amplitude_m", "gamma", "steps",
            "kinetic_energy_J", "wall_load_N", "phi_surface", "phi_bulk", "phi_com",
            "quiet", "loaded_beads", "sliding_fraction", "created_fraction",
            "sliding_fraction_by_slip_m", "n_contacts_before")


def stage_costs(run_dir: Path, proto: Protocol) -> list[dict[str, Any]]:
    """Particle-steps and LIGGGHTS seconds of each stage, from its segments' records."""
    n = cp.n_particles(proto)
    out = []
    for i, st in enumerate(proto.stages):
        steps = seconds = 0.0
        for rec_path in sorted((Path(run_dir) / "stages").glob(f"{i:02d}-*/seg*/{RECORD}")):
            rec = store.read_json(rec_path)
            steps += sum(t.get("steps", 0) for t in rec.get("taps", []) if t.get("index", 0))
            seconds += float(rec.get("liggghts_s") or 0.0)
        out.append({"index": i, "kind": st.kind, "key": proto.stage_hash(i),
                    "particle_steps": n * steps, "liggghts_s": seconds})
    return out


def segment_commits(run_dir: Path) -> list[dict[str, Any]]:
    """The distinct commits recorded by a run's segments, in stage order (segments recorded
    before the key existed give none)."""
    out: list[dict[str, Any]] = []
    for rec_path in sorted((Path(run_dir) / "stages").glob(f"*/seg*/{RECORD}")):
        c = store.read_json(rec_path).get("commit")
        if c and c not in out:
            out.append(c)
    return out


def _tap_rows(taps: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: t.get(k) for k in TAP_KEYS if k in t} for t in taps]


def speckle_arrays(res: aging.AgingResult, pairs: list[tuple[int, aging.RestState]]
                   ) -> list[tuple[str, Any, str, str]]:
    """The record's datasets: the probe's table and the rest states it read."""
    rows: list[tuple[str, Any, str, str]] = [
        ("speckle/tw", res.tw, "1", "gentle taps before the first state of the pair"),
        ("speckle/lag", res.lag, "1", "taps between the two states"),
        ("speckle/g", res.g, "1", "synthetic speckle correlation (paper's Eq. 1)"),
        ("speckle/g_err", res.g_err, "1", "its sampling error over the probe's beads"),
        ("speckle/X", res.X, "1", "k0^2 <dr^2> of the relative displacements"),
        ("speckle/X_err", res.X_err if res.X_err is not None else np.full(res.X.shape, np.nan),
         "1", "standard error of X over the probe's beads"),
        ("speckle/msd", res.msd, "m^2", "mean-square relative displacement in the probe"),
        ("speckle/n_particles", res.n_particles, "1", "probe beads of each pair")]
    if not pairs:
        return rows
    ids = pairs[0][1].ids
    if any(not np.array_equal(s.ids, ids) for _, s in pairs):
        # beads lost between states: the states are left out (the speckle table stays)
        return rows
    ref = pairs[0][1].positions
    disp = np.stack([s.positions - ref for _, s in pairs]).astype(np.float32)
    boxes = [s.box for _, s in pairs]
    rows += [
        ("rest_states/t_w", np.asarray([tw for tw, _ in pairs], np.int64), "1",
         "gentle taps before the state"),
        ("rest_states/tap", np.asarray([s.tap for _, s in pairs], np.int64), "1",
         "the run's tap after which the state was kept"),
        ("rest_states/ids", ids, "1", "bead ids (every state has these, in this order)"),
        ("rest_states/radius", pairs[0][1].radii, "m", "bead radii"),
        ("rest_states/reference_position", ref, "m", "positions in the first state (float64)"),
        ("rest_states/displacement", disp, "m", "position minus reference_position, per state "
         "(float32)")]
    if all(b is not None for b in boxes):
        rows.append(("rest_states/box", np.stack(boxes), "m", "box bounds of each state"))
    return rows


def build(camp: cp.Campaign, cell: cp.Cell, pack: int, run_dir: Path, np_ranks: int,
          fit: dict[str, Any], res: aging.AgingResult,
          pairs: list[tuple[int, aging.RestState]]) -> tuple[dict[str, Any], list]:
    """The record's JSON content and datasets of one analysed and fitted pack."""
    proto = camp.protocol(cell, pack)
    with RunData(run_dir) as run:
        summary = run.summary
        periodic = run.periodic()
    if summary.get("status") != "complete":
        raise InputError("RUN", str(run_dir), "a complete run (a record is made only of one)")
    if summary.get("run_hash") != proto.run_hash():
        raise DataError(f"{run_dir}: holds run {summary.get('run_hash')}, not pack {pack} of "
                        f"{camp.name}/{cell.name} ({proto.run_hash()})")
    costs = stage_costs(run_dir, proto)
    steps = sum(c["particle_steps"] for c in costs)
    seconds = sum(c["liggghts_s"] for c in costs if c["kind"] != "prepare")
    taps_steps = sum(c["particle_steps"] for c in costs if c["kind"] != "prepare")
    fit_kept = {k: v for k, v in fit.items() if k not in ("run", "figures")}
    data: dict[str, Any] = {
        "campaign": camp.name, "cell": cell.name, "pack": pack,
        "seed": proto.stages[0].seed, "protocol": cell.protocol, "member": cell.member,
        "overrides": cell.knobs, "base_cell": cell.base,
        "run_hash": proto.run_hash(),
        "stage_keys": [proto.stage_hash(i) for i in range(len(proto.stages))],
        # the decks at the rank count the pack ran on, whatever this command's --np
        "decks_sha256": ledger.decks_digest(camp.base_protocol(cell),
                                            int(summary.get("np") or np_ranks)),
        "decks_ran_sha256": ledger.ran_decks_digest(run_dir),
        "mesh_sha256": ledger.mesh_digest(proto),
        "liggghts_version": summary.get("liggghts_version"), "np": summary.get("np"),
        "taplab_version": summary.get("taplab_version"),
        # the code that ran each segment (a pack resumed across sessions may have several)
        # and the code that analysed, fitted and filed it
        "commits_ran": segment_commits(run_dir), "commit": provenance.RUNNING,
        "python": platform.python_version(), "machine": provenance.machine(),
        "written_utc": provenance.now_utc(),
        "n_particles": int(summary["n_particles"]), "gentle_taps": cp.gentle_taps(proto),
        "cost": {"particle_steps": steps, "liggghts_s": summary.get("liggghts_time_s"),
                 "speed": taps_steps / seconds if seconds > 0 else None,
                 "stages": costs},
        "controls": fit.get("controls"), "controls_passed": (fit.get("controls") or {})
        .get("passed"), "at_rest": fit.get("at_rest"),
        "probing_stage": res.stage, "periodic": list(periodic),
        "initial": summary.get("initial"), "stages": summary.get("stages"),
        "taps": _tap_rows(summary.get("taps", [])),
        "fit": store.jsonable(fit_kept),
    }
    return data, speckle_arrays(res, pairs)


def record_pack(camp: cp.Campaign, cell: cp.Cell, pack: int, run_dir: Path,
                root: Path, np_ranks: int = 1) -> ledger.Written:
    """Analyse and fit a finished pack, then file its record in the ledger at ``root``.

    The run's own ``fit.json`` and ``run.h5`` get the analysis too (no figures: a record is
    made where speed matters; ``taplab report`` on the run directory draws them).
    """
    run_dir = Path(run_dir)
    analyze_run(run_dir, figures=False)
    fit, res = fit_and_analyse(run_dir, FitOptions(figures=False))
    with RunData(run_dir) as run:
        states = readers.rest_states(run)
        _, pairs = aging.waiting_times(states, run.taps, res.stage)
    data, datasets = build(camp, cell, pack, run_dir, np_ranks, fit, res, pairs)
    arrays = {name: arr for name, arr, _, _ in datasets}
    attrs = {"campaign": camp.name, "cell": cell.name, "pack": pack,
             "stage": res.stage, "method": res.method, "period_x_m": res.period_x or 0.0,
             "n_states": res.n_states, "displacement_scale": res.displacement_scale,
             "optics_json": store_json(dataclasses.asdict(res.optics)),
             "probe_json": store_json({"relative_height": res.probe.relative_height,
                                       "thickness_d": res.probe.thickness_d,
                                       "wall_margin_d": res.probe.wall_margin_d})}
    return ledger.write_record(root, data,
                               lambda path: ledger.write_arrays_h5(path, datasets, attrs),
                               arrays)


def store_json(obj: Any) -> str:
    """Canonical JSON text of ``obj`` (an attribute of the record's HDF5 file)."""
    return json.dumps(store.jsonable(obj), sort_keys=True)
