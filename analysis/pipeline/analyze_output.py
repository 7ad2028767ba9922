"""What :func:`taplab.analysis.pipeline.analyze.analyze_run` writes: ``/analysis`` of
``run.h5``, the yield columns of ``/taps`` and ``summary.json``, the contact figures.

The layout of what is written is described in :mod:`taplab.analysis.pipeline.analyze`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from taplab.analysis.contacts import Material
from taplab.analysis.figures import contacts as fig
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


def write_summary(run: RunData, per_state: list[dict], per_tap: list[dict], amps: dict,
                  sigma0: float) -> dict:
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
    run.write_summary(summary)
    return {"n_states": len(per_state), "taps": taps, "per_amplitude": per_amp}


def _write_taps_table(h5, per_tap: list[dict]) -> None:
    """Fill /taps/sliding_fraction and /taps/n_contacts (a group of columns) of run.h5."""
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
                           [r["summary"]["yielded_fraction"] for r in per_tap])
        fig.omega_y(d / "contacts_omega_y.png",
                    [(f"A = {a} m" if a is not None else "taps", v["omega"])
                     for a, v in amps.items()])
        for i, (a, v) in enumerate(amps.items()):
            fig.renewed(d / f"contacts_p_rej_A{i}.png", v["rej"],
                        label=f"(A = {a} m)" if a is not None else "")
