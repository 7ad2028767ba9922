"""What :func:`taplab.analysis.pipeline.analyze.analyze_run` writes: ``/analysis`` of
``run.h5``, the yield columns of ``/taps`` and ``summary.json``, the contact figures.

The layout of what is written is described in :mod:`taplab.analysis.pipeline.analyze`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from taplab.analysis.contacts import Material
from taplab.analysis.figures import contacts as fig
from taplab.analysis.yields import SLIP_THRESHOLDS_M as Y_THRESHOLDS
from taplab.analysis.yields import threshold_key
from taplab.workflow import store
from taplab.workflow.layout import tap_name
from taplab.workflow.rundata import RunData


def write_h5(run: RunData, per_state: list[dict], per_tap: list[dict], amps: dict,
             probe: dict | None, sigma0: float, material: Material, ctol: float,
             stol: float) -> None:
    """Replace ``/analysis`` of run.h5 and fill the yield columns of ``/taps``."""
    with run.rewrite() as h5:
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
            g = an.require_group(f"contacts/{tap_name(r['tap'])}")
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
            g = an.require_group(f"yields/{tap_name(rec['tap'])}")
            store.put(g, "slid", ev.slid[:ev.n_pairs_after], "1",
                      "pair contacts of this state that slid in this tap")
            store.put(g, "slid_walls", ev.slid[ev.n_pairs_after:], "1")
            store.put(g, "created", ev.created, "1", "contacts of this state, new")
            store.put(g, "lost", ev.lost, "1", "contacts of the previous state, gone")
            store.put(g, "slip", ev.slip, "1", "slip / (mu F_n / k_t), previous state")
            if ev.slip_m is not None:
                store.put(g, "slip_m", ev.slip_m, "m", "slip as a length, previous state")
            for k, v in ev.summary().items():
                if isinstance(v, dict):  # by-threshold fractions: one attribute each
                    for kk, vv in v.items():
                        g.attrs[f"{k}[{kk}]"] = vv
                else:
                    g.attrs[k] = v
            g.attrs["amplitude_m"] = np.nan if rec["amplitude"] is None else rec["amplitude"]
        y = an.require_group("yields")
        store.put(y, "tap", [r["tap"] for r in per_tap], "1")
        store.put(y, "yield_fraction", [r["F"] for r in per_tap], "1",
                  "(lost + slid) / contacts before the tap")
        store.put(y, "created_fraction", [r["summary"]["created_fraction"] for r in per_tap],
                  "1", "created / contacts after the tap")
        for name in ("lost", "created", "slid", "n_before", "n_after"):
            store.put(y, name, [r["summary"][name] for r in per_tap], "1")
        _write_slip_histogram(an, per_tap)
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
            _write_probe(y, an, probe, per_state)
        _write_taps_table(h5, per_tap)


def _write_probe(y, an, probe: dict, per_state: list[dict]) -> None:
    """Depth statistics of the probing amplitude in newtons, as the model comparison reads."""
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


#: Bins of the slip histogram: 4 per decade from 1e-15 m (below the kinematic noise of a
#: dumped state) to 1e-5 m (a fifth of a bead); slips outside are counted apart.
SLIP_EDGES_M = np.logspace(-15, -5, 41)


def slip_histogram(per_tap: list[dict]) -> dict[str, np.ndarray]:
    """Per tap: counts of the old contacts' slips (m) in :data:`SLIP_EDGES_M`, and those
    below and above them and lost."""
    counts, below, above, lost = [], [], [], []
    for rec in per_tap:
        ev = rec["events"]
        s_m = ev.slip_m if ev.slip_m is not None else np.full(ev.n_before, np.nan)
        kept = s_m[np.isfinite(s_m)]
        counts.append(np.histogram(kept, SLIP_EDGES_M)[0])
        below.append(int(np.sum(kept < SLIP_EDGES_M[0])))
        above.append(int(np.sum(kept >= SLIP_EDGES_M[-1])))
        lost.append(int(ev.lost.sum()))
    n_bins = len(SLIP_EDGES_M) - 1
    return {"tap": np.array([r["tap"] for r in per_tap], dtype=np.int64),
            "counts": np.array(counts, dtype=np.int64).reshape(len(per_tap), n_bins),
            "below": np.array(below, dtype=np.int64), "above": np.array(above, dtype=np.int64),
            "lost": np.array(lost, dtype=np.int64)}


def _write_slip_histogram(an, per_tap: list[dict]) -> None:
    h = slip_histogram(per_tap)
    g = an.require_group("slip_histogram")
    store.put(g, "edges", SLIP_EDGES_M, "m", "bin edges of the slip of the old contacts")
    store.put(g, "tap", h["tap"], "1")
    store.put(g, "counts", h["counts"], "1", "contacts per slip bin, one row per tap")
    for name, desc in (("below", "slips below the first edge (incl. 0)"),
                       ("above", "slips above the last edge"), ("lost", "contacts lost")):
        store.put(g, name, h[name], "1", desc)


def controls(per_tap: list[dict], probe_amplitude: float | None) -> dict:
    """The null-tap control beside the probing taps: F and its absolute-slip fractions.

    A null tap (amplitude 0: the tap's duration with the cell at rest) slides only what was
    still moving; a gentle tap's F must stand far above it for F to be the tap's.
    """
    def block(recs: list[dict]) -> dict:
        if not recs:
            return {"n_taps": 0}
        F = np.array([r["F"] for r in recs], float)
        keys = recs[0]["summary"]["sliding_fraction_by_slip_m"].keys()
        return {"n_taps": len(recs), "taps": [r["tap"] for r in recs],
                "mean_F": float(np.nanmean(F)),
                "sem_F": float(np.nanstd(F, ddof=1) / np.sqrt(len(F))) if len(F) > 1 else None,
                "mean_sliding_fraction_by_slip_m": {
                    k: float(np.nanmean([r["summary"]["sliding_fraction_by_slip_m"][k]
                                         for r in recs])) for k in keys}}

    null = [r for r in per_tap if r["amplitude"] == 0.0]
    probe = [r for r in per_tap if probe_amplitude is not None
             and r["amplitude"] == probe_amplitude]
    out = {"null": block(null), "probe": block(probe), "probe_amplitude_m": probe_amplitude}
    if null and probe and out["probe"]["mean_F"] > 0:
        out["null_over_probe_F"] = out["null"]["mean_F"] / out["probe"]["mean_F"]
    return out


def write_summary(run: RunData, per_state: list[dict], per_tap: list[dict], amps: dict,
                  sigma0: float, probe_amplitude: float | None = None) -> dict:
    """Fill the yield fractions and contact statistics of summary.json; return the headline."""
    summary = run.summary
    taps = summary.get("taps") or []
    by_tap = {r["tap"]: r for r in per_tap}
    by_state = {r["tap"]: r for r in per_state}
    for row in taps:
        idx = row.get("index")
        if idx is None:
            continue
        rec = by_tap.get(int(idx))
        row["sliding_fraction"] = None if rec is None else rec["F"]
        row.pop("yielded_fraction", None)  # written by older versions: now sliding_fraction
        if rec is not None:
            sm = rec["summary"]
            row["n_contacts_before"] = sm["n_before"]
            row["yield_uncertain"] = sm["n_uncertain"]
            row["created_fraction"] = sm["created_fraction"]
            row["sliding_fraction_by_slip_m"] = sm["sliding_fraction_by_slip_m"]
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
    ctl = controls(per_tap, probe_amplitude)
    summary["contacts"] = {
        "sigma0_N": sigma0,
        "first_state": {"tap": per_state[0]["tap"], **first.summary()},
        "last_state": {"tap": per_state[-1]["tap"], **last.summary()},
        "per_amplitude": per_amp,
        "controls": ctl,
    }
    run.write_summary(summary)
    return {"n_states": len(per_state), "taps": taps, "per_amplitude": per_amp,
            "controls": ctl}


def _write_taps_table(h5, per_tap: list[dict]) -> None:
    """Fill /taps/sliding_fraction and /taps/n_contacts (a group of columns) of run.h5."""
    if "taps" not in h5 or not hasattr(h5["taps"], "keys") or "index" not in h5["taps"]:
        return
    index = np.asarray(h5["taps"]["index"][()], int)
    by_tap = {r["tap"]: r for r in per_tap}

    def column(get) -> np.ndarray:
        return np.array([get(by_tap[i]) if i in by_tap else np.nan for i in index], float)

    store.put(h5["taps"], "sliding_fraction", column(lambda r: r["F"]), "1",
              "(lost + slid) / contacts before the tap: the trap model's F")
    store.put(h5["taps"], "created_fraction",
              column(lambda r: r["summary"]["created_fraction"]), "1",
              "contacts the tap created / contacts after it")
    store.put(h5["taps"], "n_contacts", column(lambda r: r["summary"]["n_before"]), "1",
              "contacts before the tap")
    if "yielded_fraction" in h5["taps"]:
        del h5["taps"]["yielded_fraction"]  # older analyses: now sliding_fraction
    thresholds = Y_THRESHOLDS
    by_slip = np.array([[by_tap[i]["summary"]["sliding_fraction_by_slip_m"].get(
        threshold_key(t), np.nan) if i in by_tap else np.nan for t in thresholds]
        for i in index], float).reshape(len(index), len(thresholds))
    store.put(h5["taps"], "sliding_fraction_by_slip_m", by_slip, "1",
              "(lost + old contacts that slipped more than the threshold) / contacts before")
    h5["taps"]["sliding_fraction_by_slip_m"].attrs["thresholds_m"] = np.array(thresholds)


def figures(d: Path, per_state: list[dict], per_tap: list[dict], amps: dict,
            material: Material) -> None:
    """The contact figures ``contacts_*.png`` into the directory ``d``."""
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
                           [r["summary"]["created_fraction"] for r in per_tap])
        fig.slip_distribution(d / "contacts_slip.png", SLIP_EDGES_M, slip_histogram(per_tap),
                              np.array([str(r["stage"]) for r in per_tap]),
                              np.array([r["summary"]["n_before"] for r in per_tap]),
                              Y_THRESHOLDS)
        fig.omega_y(d / "contacts_omega_y.png",
                    [(f"A = {a} m" if a is not None else "taps", v["omega"])
                     for a, v in amps.items()])
        for i, (a, v) in enumerate(amps.items()):
            fig.renewed(d / f"contacts_p_rej_A{i}.png", v["rej"],
                        label=f"(A = {a} m)" if a is not None else "")
