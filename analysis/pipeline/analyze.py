"""Analysing one run: contact statistics, yield events and the trap model's inputs.

:func:`analyze_run` reads the kept rest states ``/states/TTTTTT`` of a run and the material of
its parameters (``scene.beads.youngs_modulus_pa``, ``poisson_ratio``, ``friction``), through
:class:`~taplab.workflow.rundata.RunData`, and writes (``run.h5`` is rewritten atomically:
copied beside itself, modified, renamed over)::

    /analysis                 attrs sigma0 [N] (mean normal force), mu, material, tolerances
    /analysis/states/         one row per kept state: tap, n_contacts, mean_fn, coordination,
                              coordination_no_rattlers, rattler_fraction,
                              fraction_at_coulomb_limit, tail_beta, phi_surface, phi_bulk
    /analysis/contacts/TTTTTT per contact (pairs then walls): fn, ft [N], mobilisation,
                              depth [1], at_limit; histograms of f_n/<f_n>, joint P
    /analysis/yields/TTTTTT   tap TTTTTT (states TTTTTT-1 -> TTTTTT): slid (aligned with the
                              pairs of state TTTTTT), slid_walls, created, lost, slip
    /analysis/yields          probing amplitude: depth_edges [N], n_in_bin, n_yielded,
                              rho_rej [1/N], rho_initial [1/N], rej_ratio
    /analysis/omega_y/A<k>    per tap amplitude: omega_y(depth) with 95 % intervals and the fit
    /analysis/p_rej/A<k>      per tap amplitude: joint density of renewed contacts
    /analysis/forces          probing stage: edges [N], t_w, counts of the normal forces
    /taps/sliding_fraction    and /taps/n_contacts, per tap (NaN where a state is missing)

fills ``sliding_fraction`` of every tap in ``RUN/summary.json`` (and ``phi_surface`` /
``phi_bulk`` where still empty) and writes figures to ``RUN/figures/contacts_*.png``
(:mod:`taplab.analysis.pipeline.analyze_output`). The probing amplitude is that of the run's
probing stage (:meth:`~taplab.workflow.rundata.RunData.probing_stage`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import contacts as C
from taplab.analysis import yield_stats
from taplab.analysis import yields as Y
from taplab.analysis.pipeline import analyze_output, readers
from taplab.workflow import sweeps
from taplab.workflow.errors import ConfigError, DataError, InputError, TaplabError
from taplab.workflow.layout import RunLayout, state_key
from taplab.workflow.packing import phi_bulk, phi_surface
from taplab.workflow.rundata import RunData
from taplab.workflow.rundir import holder


@dataclass
class AnalyzeOptions:
    """What ``taplab analyze`` does; the fields mirror its command-line options.

    Attributes
    ----------
    slip_tolerance, coulomb_tolerance
        Thresholds of :mod:`taplab.analysis.yields` and :mod:`taplab.analysis.contacts`
        (``None``: their defaults).
    depth_bins
        Equal-count trap-depth bins of omega_y.
    figures
        Write the PNG figures.
    ignore_lock
        Analyse even while another process holds the run's lock.
    """

    slip_tolerance: float | None = None
    coulomb_tolerance: float | None = None
    depth_bins: int = 12
    figures: bool = True
    ignore_lock: bool = False

    def tolerances(self) -> tuple[float, float]:
        """(Coulomb tolerance, slip tolerance), checked."""
        ctol = C.COULOMB_TOLERANCE if self.coulomb_tolerance is None \
            else float(self.coulomb_tolerance)
        stol = Y.SLIP_TOLERANCE if self.slip_tolerance is None else float(self.slip_tolerance)
        if not 0 < ctol < 1:
            raise InputError("--coulomb-tolerance", ctol, "between 0 and 1")
        if not stol > 0:
            raise InputError("--slip-tolerance", stol, "> 0")
        return ctol, stol


def analyze_run(root: str | Path, options: AnalyzeOptions | None = None,
                **changes: Any) -> dict:
    """Analyse a run directory in place; returns the headline numbers.

    Parameters
    ----------
    root
        Run directory laid out as in :mod:`taplab.workflow.layout`.
    options
        How to analyse; keyword arguments override its fields (``figures=False``).

    Returns
    -------
    dict
        ``n_states``, ``taps`` (the per-tap rows of summary.json), ``per_amplitude`` (mean F
        and dsigma per tap amplitude) and ``notes`` (e.g. a rebuilt run.h5).
    """
    opts = dataclasses.replace(options or AnalyzeOptions(), **changes)
    root = Path(root)
    if not root.is_dir():
        raise InputError("RUN", str(root), "an existing run directory")
    run = RunData(root)
    pid = None if opts.ignore_lock else holder(run.layout)
    if pid is not None:
        raise ConfigError(f"another taplab process (pid {pid}) works on {root}; wait for it "
                          "(or use --ignore-lock)")
    if opts.depth_bins < 2:
        raise InputError("--depth-bins", opts.depth_bins, ">= 2")
    if not run.has_params:
        raise InputError("RUN", str(root), "a run directory with params.json")
    if not run.has_h5:
        raise InputError("RUN", str(root), "a run directory with run.h5 (run it first)")
    material = readers.material(run)
    ctol, stol = opts.tolerances()
    with run:
        per_state, per_tap, skipped = _records(run, ctol, stol)
        probe_amp = run.stage_amplitude(run.probing_stage())
    if not per_state:
        raise DataError(f"{run.layout.h5}: no kept state holds pair contacts")
    sigma0 = float(np.mean([r["mean_fn"] for r in per_state if np.isfinite(r["mean_fn"])]))
    amps = _per_amplitude(per_tap, opts.depth_bins, material.friction)
    if not any(a is not None for a in amps):
        probe_amp = None  # taps without amplitudes: their one group is the probe
    probe = {"amplitude": probe_amp, **amps[probe_amp]} if probe_amp in amps else None
    analyze_output.write_h5(run, per_state, per_tap, amps, probe, sigma0, material, ctol, stol)
    out = analyze_output.write_summary(run, per_state, per_tap, amps, sigma0, probe_amp)
    if opts.figures:
        analyze_output.figures(run.layout.figures, per_state, per_tap, amps, material)
    out["notes"] = list(run.notes)
    if skipped:
        out["notes"].append(f"no yield fraction for tap(s) {', '.join(map(str, skipped))}: "
                            "the modulus changed between the two states (a re-settle, not "
                            "a tap)")
    return out


def analyze_sweep(root: str | Path, options: AnalyzeOptions | None = None,
                  progress: Callable[[str], None] | None = None) -> dict[str, dict]:
    """Analyse every member of a sweep directory; returns their results by directory.

    Every member is tried; the first failure is raised once all have been (the other members
    are still worth analysing).
    """
    out, failed = analyze_each(sweeps.members(Path(root)), options, progress)
    if failed:
        raise failed[0]
    return out


def analyze_each(runs: Iterable[Path], options: AnalyzeOptions | None = None,
                 progress: Callable[[str], None] | None = None
                 ) -> tuple[dict[str, dict], list[TaplabError]]:
    """Analyse each run of ``runs``, going on past a failure.

    Returns
    -------
    (dict, list)
        The results by directory, and the errors of the runs that could not be analysed (the
        caller decides when to raise: the other runs are still worth analysing).
    """
    say = progress or (lambda _line: None)
    out: dict[str, dict] = {}
    failed: list[TaplabError] = []
    for run in runs:
        say(f"== {run}")
        try:
            out[str(run)] = res = analyze_run(run, options)
        except TaplabError as exc:
            say(f"  not analysed: {exc}")
            failed.append(exc)
            continue
        for line in describe(res, run):
            say(line)
    return out, failed


def describe(out: dict, root: str | Path) -> list[str]:
    """The lines ``taplab analyze`` prints about one run (``out`` of :func:`analyze_run`)."""
    n_taps = sum(1 for t in out["taps"] if t.get("sliding_fraction") is not None)
    lines = [f"analysed {out['n_states']} rest states, {n_taps} taps with a yield fraction; "
             f"results in {RunLayout(Path(root)).h5}"]
    for amp, row in out["per_amplitude"].items():
        lines.append(f"  amplitude {amp} m: {row['n_taps']} taps, mean F = "
                     f"{row['mean_F']:.4g}, dsigma/<f_n> = {row['dsigma']:.3g}")
    lines.extend(f"  note: {n}" for n in out.get("notes", []))
    return lines


# --------------------------------------------------------------------------- per state, per tap


def _records(run: RunData, ctol: float, stol: float
             ) -> tuple[list[dict], list[dict], list[int]]:
    """Statistics of every kept state with contacts, and the yields of consecutive ones.

    Each state is read with the modulus of its stage. Two consecutive states of different
    moduli are not compared (the spring ranges differ; the pack re-settled between them):
    their taps are returned as skipped.
    """
    taps = run.taps
    if not run.kept_taps():
        raise DataError(f"{run.layout.h5}: no kept state under /states")
    period, window = run.periods(), run.window()
    amp_of, stage_of = {}, {}
    if "index" in taps:
        for k, idx in enumerate(np.asarray(taps["index"], int)):
            if "amplitude_m" in taps:
                amp_of[int(idx)] = float(taps["amplitude_m"][k])
            if "stage" in taps:
                stage_of[int(idx)] = str(taps["stage"][k])
    per_state, per_tap, skipped = [], [], []
    prev = prev_tap = None
    for sv in run.iter_states():
        tap = sv.tap
        material = readers.material(run, tap)
        if not sv.is_group("pairs"):
            # a state kept without its contacts breaks the chain of yields
            if prev is not None:
                prev.pop("state", None)
            prev = prev_tap = None
            continue
        part = sv.columns("particles")
        if part is None or not {"id", "position", "radius"} <= set(part):
            rec = _contacts_only_record(material, sv, tap, ctol, period)
            state = None
        else:
            try:
                state = readers.contact_state(sv, period)
            except DataError as exc:
                raise DataError(f"{run.layout.h5}: snapshot /{state_key(sv.key)}: {exc}"
                                ) from None
            rec = _state_record(material, state, tap, ctol, window)
        rec["modulus"] = material.youngs_modulus
        per_state.append(rec)
        if (prev is not None and state is not None and prev.get("state") is not None
                and tap == prev_tap + 1):
            if prev["modulus"] != rec["modulus"]:
                skipped.append(tap)
            else:
                ev = Y.detect_yields(prev["state"], state, material, tolerance=stol)
                per_tap.append(_tap_record(ev, prev, rec, tap, amp_of.get(tap),
                                           stage_of.get(tap)))
        if prev is not None:
            prev.pop("state", None)  # positions are only needed by the next tap
        prev, prev_tap = rec, tap
    return per_state, per_tap, skipped


def _state_record(material: C.Material, state: Y.ContactState, tap: int, ctol: float,
                  window) -> dict:
    pr = state.index_of(state.pairs["id_i"]), state.index_of(state.pairs["id_j"])
    pair_radii = (state.radius[pr[0]], state.radius[pr[1]])
    wall_radii = (state.radius[state.index_of(state.walls["id_particle"])]
                  if state.walls is not None and state.n_walls else None)
    forces = C.contact_forces(material, state.pairs, state.walls if state.n_walls else None,
                              None, pair_radii, wall_radii)
    wall_ids = state.walls["id_particle"] if state.n_walls else None
    stats = C.rest_state_stats(forces, (state.pairs["id_i"], state.pairs["id_j"]), wall_ids,
                               state.particle_id, ctol)
    phi_s = phi_b = float("nan")
    if window is not None:
        phi_s = phi_surface(state.position, state.radius, window)
        phi_b = phi_bulk(state.position, state.radius, window)
    return {"tap": tap, "forces": forces, "stats": stats, "mean_fn": stats.mean_fn,
            "phi_surface": phi_s, "phi_bulk": phi_b, "state": state,
            "at_limit": forces.at_limit(ctol)}


def _contacts_only_record(material: C.Material, sv, tap: int, ctol: float, period) -> dict:
    """Statistics of a state kept with contacts but without particles (R* from geometry)."""
    pairs = sv.columns("pairs")
    walls = sv.columns("walls")
    if walls is not None and not len(walls.get("id_particle", ())):
        walls = None
    forces = C.contact_forces(material, pairs, walls, period=period)
    stats = C.rest_state_stats(forces, (pairs["id_i"], pairs["id_j"]),
                               None if walls is None else walls["id_particle"], None, ctol)
    return {"tap": tap, "forces": forces, "stats": stats, "mean_fn": stats.mean_fn,
            "phi_surface": float("nan"), "phi_bulk": float("nan"), "state": None,
            "at_limit": forces.at_limit(ctol)}


def _tap_record(ev: Y.YieldEvents, before: dict, after: dict, tap: int, amplitude,
                stage) -> dict:
    fb, fa = before["forces"], after["forces"]
    # trap depth in newtons; scaled by the run's sigma0 later
    u = fb.friction * fb.fn - fb.ft
    renew = ev.renewed_after
    return {"tap": tap, "events": ev, "amplitude": amplitude, "stage": stage,
            "u_before": u, "yielded": ev.yielded_before, "mean_fn_before": before["mean_fn"],
            "renewed_fn": fa.fn[renew], "renewed_ft": fa.ft[renew],
            "renewed_u": fa.friction * fa.fn[renew] - fa.ft[renew],
            "all_u_before": u, "n_pairs_after": after["state"].n_pairs,
            "F": ev.yield_fraction, "summary": ev.summary(),
            "mean_fn_after": after["mean_fn"], "finite": bool(np.isfinite(ev.yield_fraction))}


def _per_amplitude(per_tap: list[dict], depth_bins: int, friction: float) -> dict:
    groups: dict = {}
    for rec in per_tap:
        groups.setdefault(rec["amplitude"], []).append(rec)
    out = {}
    for amp, recs in sorted(groups.items(), key=lambda kv: (kv[0] is None, kv[0] or 0.0)):
        s0 = float(np.mean([r["mean_fn_before"] for r in recs]))
        depth = np.concatenate([r["u_before"] for r in recs]) / s0
        yielded = np.concatenate([r["yielded"] for r in recs])
        edges = np.unique(np.quantile(depth, np.linspace(0, 1, depth_bins + 1)))
        edges[-1] = np.nextafter(edges[-1], np.inf)
        edges[0] = min(edges[0], 0.0)
        om = yield_stats.omega_y(depth, yielded, edges)
        fn = np.concatenate([r["renewed_fn"] for r in recs])
        ft = np.concatenate([r["renewed_ft"] for r in recs])
        rej = yield_stats.p_rej(fn, ft, s0, friction)
        F = np.array([r["F"] for r in recs])
        out[amp] = {"records": recs, "sigma0": s0, "omega": om, "rej": rej,
                    "n_taps": len(recs), "mean_F": float(np.nanmean(F)) if len(F) else np.nan,
                    "dsigma": om.dsigma}
    return out
