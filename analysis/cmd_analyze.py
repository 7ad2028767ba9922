"""``taplab analyze RUN``: contact statistics, yield events and the model's inputs of a run.

Reads the kept rest states ``/states/TTTTTT`` of ``RUN/run.h5`` and the material of
``RUN/params.json`` (``scene.beads.youngs_modulus_pa``, ``poisson_ratio``, ``friction``), and
writes (``run.h5`` is rewritten atomically: copied beside itself, modified, renamed over)::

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
``phi_bulk`` where still empty) and writes figures to ``RUN/figures/contacts_*.png``.
"""

from __future__ import annotations

import os
from pathlib import Path

from taplab.workflow.errors import ConfigError, DataError, InputError, TaplabError

HELP = "contact statistics, yield fractions and omega_y / P_rej of a run into run.h5"


def register(subparsers) -> None:
    """Add the ``analyze`` subcommand."""
    p = subparsers.add_parser(
        "analyze", help=HELP,
        description=(
            "Analyse the kept rest states of a run directory: force distributions, "
            "mobilisation and trap depths, coordination, contacts at the Coulomb limit; "
            "between consecutive states, the contacts lost, created and slid by each tap "
            "(their sum over the contacts before it is the yield fraction F, written as "
            "sliding_fraction in summary.json); per tap amplitude the measured omega_y(depth) "
            "and the distribution of renewed contacts P_rej. Results go to run.h5 under "
            "/analysis and figures to RUN/figures."))
    p.add_argument("run", metavar="RUN", help="run directory (holds params.json and run.h5), "
                   "or a sweep's directory: every run directory in it is analysed")
    p.add_argument("--slip-tolerance", type=float, default=None,
                   help="slip above which a contact slid, in units of its spring length at the "
                        "Coulomb limit mu F_n / k_t (default 1e-2)")
    p.add_argument("--coulomb-tolerance", type=float, default=None,
                   help="a contact is at the Coulomb limit when k_t |history| / (mu F_n) >= 1 - "
                        "this (default 1e-3)")
    p.add_argument("--depth-bins", type=int, default=12,
                   help="number of trap-depth bins (equal counts) for omega_y (default 12)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--ignore-lock", action="store_true",
                   help="analyse even if RUN/lock says another process works on the run")
    p.set_defaults(func=run)


def run(args) -> int:
    """Entry point of ``taplab analyze`` (one run, or every member of a sweep directory)."""
    import argparse

    from taplab.analysis import sweeps

    found = sweeps.members(Path(args.run))
    if not found:
        return _run_one(args)
    failed: list[TaplabError] = []
    for member in found:
        print(f"== {member}")
        try:
            _run_one(argparse.Namespace(**{**vars(args), "run": str(member)}))
        except TaplabError as exc:
            # the other members are still worth analysing; the failure is raised at the end
            print(f"  not analysed: {exc}")
            failed.append(exc)
    if failed:
        raise failed[0]
    return 0


def _run_one(args) -> int:
    from taplab.workflow.layout import RunLayout

    root = Path(args.run)
    layout = RunLayout(root)
    if not root.is_dir():
        raise InputError("RUN", str(root), "an existing run directory")
    from taplab.workflow.rundir import holder

    pid = None if args.ignore_lock else holder(layout)
    if pid is not None:
        raise ConfigError(f"another taplab process (pid {pid}) works on {root}; wait for it "
                          "(or use --ignore-lock)")
    if args.depth_bins < 2:
        raise InputError("--depth-bins", args.depth_bins, ">= 2")
    out = analyze_run(root, slip_tolerance=args.slip_tolerance,
                      coulomb_tolerance=args.coulomb_tolerance, depth_bins=args.depth_bins,
                      figures=not args.no_figures)
    n_taps = sum(1 for t in out["taps"] if t.get("sliding_fraction") is not None)
    print(f"analysed {out['n_states']} rest states, {n_taps} taps with a yield fraction; "
          f"results in {layout.h5}")
    for amp, row in out["per_amplitude"].items():
        print(f"  amplitude {amp} m: {row['n_taps']} taps, mean F = {row['mean_F']:.4g}, "
              f"dsigma/<f_n> = {row['dsigma']:.3g}")
    return 0


# --------------------------------------------------------------------------- the analysis


def material_from_params(params: dict, source: str):
    """The bead material from ``params["scene"]["beads"]``."""
    from taplab.analysis.contacts import Material

    try:
        beads = params["scene"]["beads"]
        vals = (float(beads["youngs_modulus_pa"]), float(beads["poisson_ratio"]),
                float(beads["friction"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError("scene.beads", str(exc), "youngs_modulus_pa, poisson_ratio and "
                         "friction as numbers", source) from None
    return Material(*vals)


def periods_from_params(params: dict):
    """(3,) periods of the window (inf on non-periodic axes), or None if unknown."""
    import numpy as np

    cell = params.get("scene", {}).get("cell", {}) if isinstance(params, dict) else {}
    beads = params.get("scene", {}).get("beads", {}) if isinstance(params, dict) else {}
    d = beads.get("diameter_m")
    out = np.full(3, np.inf)
    for axis, key in ((0, "x"), (1, "y")):
        if not cell.get(f"periodic_{key}", axis == 0):
            continue
        size = cell.get(f"window_{key}_m")
        if not size and d and cell.get(f"window_{key}_diameters"):
            size = float(cell[f"window_{key}_diameters"]) * float(d)
        if not size:
            return None
        out[axis] = float(size)
    return out


def _window(params: dict):
    try:
        from taplab.workflow.packing import Window
    except ImportError:
        return None
    cell = params.get("scene", {}).get("cell", {})
    d = params.get("scene", {}).get("beads", {}).get("diameter_m")
    sizes = []
    for key in ("x", "y"):
        size = cell.get(f"window_{key}_m")
        if not size and d and cell.get(f"window_{key}_diameters"):
            size = float(cell[f"window_{key}_diameters"]) * float(d)
        if not size:
            return None
        sizes.append(float(size))
    return Window(sizes[0], sizes[1], bool(cell.get("periodic_x", True)),
                  bool(cell.get("periodic_y", False)))


def _taps_table(h5) -> dict:
    import numpy as np

    if "taps" not in h5 or not hasattr(h5["taps"], "keys"):
        return {}
    out = {}
    for k, ds in h5["taps"].items():
        a = ds[()]
        if a.dtype.kind in "OS":
            a = np.array([v.decode() if isinstance(v, bytes) else str(v) for v in a])
        out[k] = a
    return out


def analyze_run(root: str | os.PathLike[str], slip_tolerance: float | None = None,
                coulomb_tolerance: float | None = None, depth_bins: int = 12,
                figures: bool = True) -> dict:
    """Analyse a run directory in place; returns the headline numbers.

    Parameters
    ----------
    root
        Run directory laid out as in :mod:`taplab.workflow.layout`.
    slip_tolerance, coulomb_tolerance
        Thresholds of :mod:`taplab.analysis.yields` and :mod:`taplab.analysis.contacts`.
    depth_bins
        Equal-count trap-depth bins of omega_y.
    figures
        Write the PNG figures.
    """
    import h5py
    import numpy as np
    from taplab.analysis import contacts as C
    from taplab.analysis import yields as Y
    from taplab.workflow import store
    from taplab.workflow.layout import RunLayout

    layout = RunLayout(Path(root))
    if not layout.params.exists():
        raise InputError("RUN", str(root), "a run directory with params.json")
    if not layout.h5.exists():
        raise InputError("RUN", str(root), "a run directory with run.h5 (run it first)")
    params = store.read_json(layout.params)
    material = material_from_params(params, str(layout.params))
    period = periods_from_params(params)
    window = _window(params)
    ctol = C.COULOMB_TOLERANCE if coulomb_tolerance is None else float(coulomb_tolerance)
    stol = Y.SLIP_TOLERANCE if slip_tolerance is None else float(slip_tolerance)
    if not 0 < ctol < 1:
        raise InputError("--coulomb-tolerance", ctol, "between 0 and 1")
    if not stol > 0:
        raise InputError("--slip-tolerance", stol, "> 0")

    try:
        h5 = h5py.File(layout.h5, "r")
    except OSError as exc:
        raise DataError(f"{layout.h5}: cannot open as HDF5 ({exc})") from None
    with h5:
        taps = _taps_table(h5)
        keys = sorted(h5.get("states", {}).keys(), key=int)
        if not keys:
            raise DataError(f"{layout.h5}: no kept state under /states")
        amp_of = {}
        stage_of = {}
        if "index" in taps:
            for k, idx in enumerate(np.asarray(taps["index"], int)):
                if "amplitude_m" in taps:
                    amp_of[int(idx)] = float(taps["amplitude_m"][k])
                if "stage" in taps:
                    stage_of[int(idx)] = str(taps["stage"][k])
        per_state, per_tap = [], []
        prev = prev_tap = None
        for key in keys:
            grp = h5["states"][key]
            tap = int(grp.attrs.get("tap", int(key)))
            if "pairs" not in grp:
                # a state kept without its contacts breaks the chain of yields
                if prev is not None:
                    prev.pop("state", None)
                prev = prev_tap = None
                continue
            part = grp.get("particles")
            if part is None or not {"id", "position", "radius"} <= set(part):
                rec = _contacts_only_record(C, material, grp, tap, ctol, period)
                state = None
            else:
                try:
                    state = Y.from_h5(grp, period)
                except DataError as exc:
                    raise DataError(f"{layout.h5}: snapshot /states/{key}: {exc}") from None
                rec = _state_record(C, material, state, tap, ctol, window)
            per_state.append(rec)
            if (prev is not None and state is not None and prev.get("state") is not None
                    and tap == prev_tap + 1):
                ev = Y.detect_yields(prev["state"], state, material, tolerance=stol)
                per_tap.append(_tap_record(ev, prev, rec, tap, amp_of.get(tap),
                                           stage_of.get(tap)))
            if prev is not None:
                prev.pop("state", None)  # positions are only needed by the next tap
            prev, prev_tap = rec, tap
    if not per_state:
        raise DataError(f"{layout.h5}: no kept state holds pair contacts")
    sigma0 = float(np.mean([r["mean_fn"] for r in per_state if np.isfinite(r["mean_fn"])]))
    amps = _per_amplitude(Y, per_tap, depth_bins, material.friction)
    probe = _probe(per_tap, amps)
    _write_h5(layout, per_state, per_tap, amps, probe, sigma0, material, ctol, stol)
    out = _write_summary(layout, per_state, per_tap, amps, sigma0)
    if figures:
        _figures(layout, per_state, per_tap, amps, material)
    return out


def _state_record(C, material, state, tap: int, ctol: float, window) -> dict:

    radius_of = None
    pr = state.index_of(state.pairs["id_i"]), state.index_of(state.pairs["id_j"])
    pair_radii = (state.radius[pr[0]], state.radius[pr[1]])
    wall_radii = (state.radius[state.index_of(state.walls["id_particle"])]
                  if state.walls is not None and state.n_walls else None)
    forces = C.contact_forces(material, state.pairs, state.walls if state.n_walls else None,
                              radius_of, pair_radii, wall_radii)
    wall_ids = state.walls["id_particle"] if state.n_walls else None
    stats = C.rest_state_stats(forces, (state.pairs["id_i"], state.pairs["id_j"]), wall_ids,
                               state.particle_id, ctol)
    phi_s = phi_b = float("nan")
    if window is not None:
        from taplab.workflow.packing import phi_bulk, phi_surface

        phi_s = phi_surface(state.position, state.radius, window)
        phi_b = phi_bulk(state.position, state.radius, window)
    return {"tap": tap, "forces": forces, "stats": stats, "mean_fn": stats.mean_fn,
            "phi_surface": phi_s, "phi_bulk": phi_b, "state": state,
            "at_limit": forces.at_limit(ctol)}


def _contacts_only_record(C, material, grp, tap: int, ctol: float, period) -> dict:
    """Statistics of a state kept with contacts but without particles (R* from geometry)."""
    import numpy as np

    pairs = {k: np.asarray(v[()]) for k, v in grp["pairs"].items()}
    walls = ({k: np.asarray(v[()]) for k, v in grp["walls"].items()} if "walls" in grp
             else None)
    if walls is not None and not len(walls.get("id_particle", ())):
        walls = None
    forces = C.contact_forces(material, pairs, walls, period=period)
    stats = C.rest_state_stats(forces, (pairs["id_i"], pairs["id_j"]),
                               None if walls is None else walls["id_particle"], None, ctol)
    return {"tap": tap, "forces": forces, "stats": stats, "mean_fn": stats.mean_fn,
            "phi_surface": float("nan"), "phi_bulk": float("nan"), "state": None,
            "at_limit": forces.at_limit(ctol)}


def _tap_record(ev, before: dict, after: dict, tap: int, amplitude, stage) -> dict:
    import numpy as np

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


def _per_amplitude(Y, per_tap, depth_bins: int, friction: float) -> dict:
    import numpy as np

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
        om = Y.omega_y(depth, yielded, edges)
        fn = np.concatenate([r["renewed_fn"] for r in recs])
        ft = np.concatenate([r["renewed_ft"] for r in recs])
        rej = Y.p_rej(fn, ft, s0, friction)
        F = np.array([r["F"] for r in recs])
        out[amp] = {"records": recs, "sigma0": s0, "omega": om, "rej": rej,
                    "n_taps": len(recs), "mean_F": float(np.nanmean(F)) if len(F) else np.nan,
                    "dsigma": om.dsigma}
    return out


def _probe(per_tap, amps) -> dict | None:
    """The gentlest amplitude: its taps are the probing stage whose aging the model reads."""
    known = [a for a in amps if a is not None]
    if not known and None not in amps:
        return None
    amp = min(known) if known else None
    return {"amplitude": amp, **amps[amp]}


def _write_h5(layout, per_state, per_tap, amps, probe, sigma0, material, ctol, stol) -> None:
    import shutil

    import h5py
    import numpy as np
    from taplab.workflow import store

    with store.atomic_path(layout.h5) as tmp:
        shutil.copyfile(layout.h5, tmp)
        with h5py.File(tmp, "r+") as h5:
            if "analysis" in h5:
                del h5["analysis"]
            an = h5.create_group("analysis")
            an.attrs.update(sigma0=sigma0, mu=material.friction,
                            youngs_modulus_pa=material.youngs_modulus,
                            poisson_ratio=material.poisson_ratio, slip_tolerance=stol,
                            coulomb_tolerance=ctol, sigma0_units="N")
            st = an.create_group("states")
            S = [r["stats"] for r in per_state]
            store.put(st, "tap", [r["tap"] for r in per_state], "1", "tap after which the state")
            store.put(st, "n_contacts", [s.n_contacts for s in S], "1", "pair + wall contacts")
            store.put(st, "n_pair_contacts", [s.n_pair_contacts for s in S], "1")
            store.put(st, "mean_fn", [s.mean_fn for s in S], "N", "mean normal force")
            for name in ("coordination", "coordination_no_rattlers", "rattler_fraction"):
                store.put(st, name, [s.coordination[name] for s in S], "1")
            store.put(st, "fraction_at_coulomb_limit", [s.fraction_at_coulomb_limit for s in S],
                      "1", "k_t|history| >= (1 - tol) mu F_n")
            store.put(st, "tail_beta", [s.tail["beta"] for s in S], "1",
                      "ML decay rate of P(f/<f>) above the mean")
            store.put(st, "phi_surface", [r["phi_surface"] for r in per_state], "1")
            store.put(st, "phi_bulk", [r["phi_bulk"] for r in per_state], "1")
            for r in per_state:
                g = an.require_group(f"contacts/{r['tap']:06d}")
                f, s = r["forces"], r["stats"]
                store.put(g, "fn", f.fn, "N", "normal force, pairs then walls")
                store.put(g, "ft", f.ft, "N", "elastic tangential force k_t |history|")
                store.put(g, "mobilisation", f.mobilisation, "1", "k_t|history| / (mu F_n)")
                store.put(g, "depth", f.depth(s.mean_fn), "1", "(mu F_n - F_t) / <F_n>")
                store.put(g, "at_limit", r["at_limit"], "1", "at the Coulomb limit")
                store.put(g, "fn_linear_edges", s.fn_linear.edges, "1")
                store.put(g, "fn_linear_density", s.fn_linear.density, "1")
                store.put(g, "fn_log_edges", s.fn_log.edges, "1")
                store.put(g, "fn_log_density", s.fn_log.density, "1")
                store.put(g, "joint_edges_n", s.joint_edges[0], "1")
                store.put(g, "joint_edges_t", s.joint_edges[1], "1")
                store.put(g, "joint_density", s.joint_density, "1")
            for rec in per_tap:
                ev = rec["events"]
                g = an.require_group(f"yields/{rec['tap']:06d}")
                store.put(g, "slid", ev.slid[:ev.n_pairs_after], "1",
                          "pair contacts of this state that slid in this tap")
                store.put(g, "slid_walls", ev.slid[ev.n_pairs_after:], "1")
                store.put(g, "created", ev.created, "1", "contacts of this state, new")
                store.put(g, "lost", ev.lost, "1", "contacts of the previous state, gone")
                store.put(g, "slip", ev.slip, "1", "slip / (mu F_n / k_t), previous state")
                for k, v in ev.summary().items():
                    g.attrs[k] = v
                g.attrs["amplitude_m"] = np.nan if rec["amplitude"] is None else rec["amplitude"]
            y = an.require_group("yields")
            store.put(y, "tap", [r["tap"] for r in per_tap], "1")
            store.put(y, "yield_fraction", [r["F"] for r in per_tap], "1",
                      "(lost + created + slid) / contacts before the tap")
            store.put(y, "yielded_fraction", [r["summary"]["yielded_fraction"] for r in per_tap],
                      "1", "(lost + slid) / contacts before the tap")
            for name in ("lost", "created", "slid", "n_before"):
                store.put(y, name, [r["summary"][name] for r in per_tap], "1")
            for i, (amp, row) in enumerate(amps.items()):
                om, rej = row["omega"], row["rej"]
                g = an.require_group(f"omega_y/A{i}")
                g.attrs.update(amplitude_m=np.nan if amp is None else amp, sigma0=row["sigma0"],
                               dsigma=om.dsigma, dsigma_stderr=om.dsigma_stderr,
                               amplitude_A=om.amplitude, dsigma_paper=om.dsigma_paper,
                               n_taps=row["n_taps"])
                store.put(g, "depth_edges", om.edges, "1", "trap depth / sigma0")
                store.put(g, "n", om.n, "1")
                store.put(g, "k", om.k, "1")
                store.put(g, "fraction", om.fraction, "1")
                store.put(g, "lo", om.lo, "1", "95 % Clopper-Pearson")
                store.put(g, "hi", om.hi, "1", "95 % Clopper-Pearson")
                store.put(g, "dsigma", om.dsigma, "1", "fitted dsigma / sigma0")
                g = an.require_group(f"p_rej/A{i}")
                g.attrs.update(amplitude_m=np.nan if amp is None else amp, sigma0=row["sigma0"])
                for k, v in rej.items():
                    store.put(g, k, v, "1")
            if probe is not None:
                _write_probe(store, y, an, probe, per_state)
            _write_taps_table(h5, per_tap)


def _write_probe(store, y, an, probe, per_state) -> None:
    """Depth statistics of the probing amplitude in newtons, as the model comparison reads."""
    import numpy as np

    s0 = probe["sigma0"]
    om = probe["omega"]
    edges_n = om.edges * s0
    store.put(y, "depth_edges", edges_n, "N", "trap depth u = mu sigma_n - sigma_t")
    store.put(y, "n_in_bin", om.n, "1")
    store.put(y, "n_yielded", om.k, "1")
    recs = probe["records"]
    ru = np.concatenate([r["renewed_u"] for r in recs])
    rho = np.histogram(ru, edges_n)[0] / (max(len(ru), 1) * np.diff(edges_n))
    store.put(y, "rho_rej", rho, "1/N", "depth density of renewed contacts")
    u0 = recs[0]["all_u_before"]
    store.put(y, "rho_initial", np.histogram(u0, edges_n)[0] / (max(len(u0), 1)
                                                                * np.diff(edges_n)),
              "1/N", "depth density before the first probing tap")
    store.put(y, "rej_ratio", probe["rej"]["ratio"], "1", "sigma_t / (mu sigma_n) renewed")
    y.attrs["amplitude_m"] = np.nan if probe["amplitude"] is None else probe["amplitude"]
    # normal-force histograms of the probing stage's states, t_w from its first tap
    taps = [r["tap"] for r in recs]
    first = min(taps)
    keep = [r for r in per_state if first - 1 <= r["tap"] <= max(taps)]
    edges = np.linspace(0.0, 6.0 * s0, 31)
    f = an.require_group("forces")
    store.put(f, "edges", edges, "N")
    store.put(f, "t_w", [r["tap"] - (first - 1) for r in keep], "1")
    store.put(f, "counts", np.array([np.histogram(r["forces"].fn, edges)[0] for r in keep]), "1")


def _write_summary(layout, per_state, per_tap, amps, sigma0) -> dict:
    import numpy as np
    from taplab.workflow import store

    summary = store.read_json(layout.summary) if layout.summary.exists() else {}
    taps = summary.get("taps") or []
    by_tap = {r["tap"]: r for r in per_tap}
    by_state = {r["tap"]: r for r in per_state}
    for row in taps:
        idx = row.get("index")
        if idx is None:
            continue
        rec = by_tap.get(int(idx))
        row["sliding_fraction"] = None if rec is None else rec["F"]
        if rec is not None:
            row["n_contacts_before"] = rec["summary"]["n_before"]
            row["yield_uncertain"] = rec["summary"]["n_uncertain"]
            row["yielded_fraction"] = rec["summary"]["yielded_fraction"]
        st = by_state.get(int(idx))
        if st is not None:
            for k in ("phi_surface", "phi_bulk"):
                if row.get(k) is None and np.isfinite(st[k]):
                    row[k] = st[k]
    if not taps:
        taps = [{"index": r["tap"], "amplitude_m": r["amplitude"], "stage": r["stage"],
                 "sliding_fraction": r["F"]} for r in per_tap]
        summary["taps"] = taps
    first, last = per_state[0]["stats"], per_state[-1]["stats"]
    per_amp = {str(a): {"n_taps": v["n_taps"], "mean_F": v["mean_F"], "dsigma": v["dsigma"],
                        "dsigma_stderr": v["omega"].dsigma_stderr,
                        "omega_amplitude": v["omega"].amplitude,
                        "dsigma_paper": v["omega"].dsigma_paper}
               for a, v in amps.items()}
    summary["contacts"] = {
        "sigma0_N": sigma0,
        "first_state": {"tap": per_state[0]["tap"], **first.summary()},
        "last_state": {"tap": per_state[-1]["tap"], **last.summary()},
        "per_amplitude": per_amp,
    }
    store.write_json_atomic(layout.summary, summary)
    return {"n_states": len(per_state), "taps": taps, "per_amplitude": per_amp}


def _write_taps_table(h5, per_tap) -> None:
    """Fill /taps/sliding_fraction and /taps/n_contacts (a group of columns) of run.h5."""
    import numpy as np
    from taplab.workflow import store

    if "taps" not in h5 or not hasattr(h5["taps"], "keys") or "index" not in h5["taps"]:
        return
    index = np.asarray(h5["taps"]["index"][()], int)
    by_tap = {r["tap"]: r for r in per_tap}
    F = np.array([by_tap[i]["F"] if i in by_tap else np.nan for i in index])
    n = np.array([by_tap[i]["summary"]["n_before"] if i in by_tap else np.nan for i in index])
    Y = np.array([by_tap[i]["summary"]["yielded_fraction"] if i in by_tap else np.nan
                  for i in index])
    store.put(h5["taps"], "sliding_fraction", F, "1",
              "(lost + created + slid) / contacts before the tap")
    store.put(h5["taps"], "yielded_fraction", Y, "1",
              "(lost + slid) / contacts before the tap: the trap model's F")
    store.put(h5["taps"], "n_contacts", n, "1", "contacts before the tap")


def _figures(layout, per_state, per_tap, amps, material) -> None:
    import numpy as np
    from taplab.analysis import contact_figures as fig

    d = layout.figures
    curves = [(f"state {per_state[0]['tap']}", per_state[0]["stats"])]
    if len(per_state) > 1:
        curves.append((f"state {per_state[-1]['tap']}", per_state[-1]["stats"]))
    last = per_state[-1]
    fig.force_distributions(d / "contacts_force_distribution.png", curves,
                            last["stats"].tail["beta"])
    fig.mobilisation(d / "contacts_mobilisation.png", last["forces"].mobilisation,
                     last["forces"].raw_mobilisation)
    fig.joint(d / "contacts_joint.png", last["stats"].joint_edges, last["stats"].joint_density,
              material.friction, title=f"P(sigma_n, sigma_t), state {last['tap']}")
    fig.network_series(d / "contacts_network.png", [r["tap"] for r in per_state],
                       [r["stats"].coordination["coordination"] for r in per_state],
                       [r["stats"].coordination["coordination_no_rattlers"] for r in per_state],
                       [r["stats"].fraction_at_coulomb_limit for r in per_state])
    if per_tap:
        fig.yield_fraction(d / "contacts_yield_fraction.png", [r["tap"] for r in per_tap],
                           [r["F"] for r in per_tap],
                           np.array([str(r["stage"]) for r in per_tap]),
                           [r["summary"]["yielded_fraction"] for r in per_tap])
        fig.omega_y(d / "contacts_omega_y.png",
                    [(f"A = {a} m" if a is not None else "taps", v["omega"])
                     for a, v in amps.items()])
        for i, (a, v) in enumerate(amps.items()):
            fig.renewed(d / f"contacts_p_rej_A{i}.png", v["rej"],
                        label=f"(A = {a} m)" if a is not None else "")
