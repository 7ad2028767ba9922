"""``taplab analyze`` and ``taplab fit`` end to end on a run whose answers are known.

The run (:mod:`synthetic_run`, built without LIGGGHTS in a few seconds) holds a yield
fraction F(t_w) from the trap model at x = 0.4, a speckle correlation g(t_w, t) that is exactly
exp(-(t / tau)^0.8) with tau = 10 t_w^0.2, and a compaction curve that is exactly Knight's law,
with its rest states kept on a log schedule with the state before each (gaps included). Each
number the commands publish is checked against the value it was built from.
"""

from __future__ import annotations

import math

import h5py
import numpy as np
import pytest
import synthetic_run as syn_run
from taplab.analysis import fits
from taplab.analysis.pipeline import readers
from taplab.analysis.pipeline.analyze import analyze_run
from taplab.analysis.pipeline.fit import FitOptions, fit_run
from taplab.analysis.yields import ContactState, detect_yields
from taplab.workflow.errors import DataError
from taplab.workflow.rundata import RunData


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    """The synthetic run, analysed and fitted once: (its answers, analyze's and fit's output)."""
    syn = syn_run.build(tmp_path_factory.mktemp("synthetic") / "run")
    analysed = analyze_run(syn.root, figures=False)
    fitted = fit_run(syn.root, FitOptions(figures=False))
    return syn, analysed, fitted


def _gentle_taps_with_both_states(spec: syn_run.Spec) -> list[int]:
    kept = set(spec.kept_taps())
    return [t for t in range(spec.n_pre + 1, spec.n_pre + spec.n_gentle + 1)
            if t in kept and t - 1 in kept]


def test_analyze_publishes_the_constructed_yield_fractions_and_only_those(synthetic):
    """F = (lost + slid) / contacts before, exactly as built (counts: no tolerance but
    round-off), the created fraction apart; a tap whose previous state was not kept (the
    schedule's gaps) gets no F: comparing states several taps apart would count the yields of
    all those taps as one."""
    syn, _, _ = synthetic
    s = syn_run.load_summary(syn.root)
    by_tap = {t["index"]: t for t in s["taps"]}
    measured = _gentle_taps_with_both_states(syn.spec)
    assert len(measured) == 11  # the log schedule of the spec
    for tap, row in by_tap.items():
        if tap not in measured:
            assert row["sliding_fraction"] is None, tap
            continue
        ev = syn.events[tap]
        assert row["sliding_fraction"] == pytest.approx((ev["lost"] + ev["slid"]) / ev["n_before"],
                                                        abs=1e-12)
        assert row["n_contacts_before"] == ev["n_before"]
        assert row["created_fraction"] == pytest.approx(ev["created"] / ev["n_after"], abs=1e-12)
        assert row["created_fraction"] != row["sliding_fraction"]


def test_summary_F_equals_detect_yields_on_the_states_read_from_run_h5(synthetic):
    """An independent path to the same number: the states read straight from run.h5 with
    h5py, handed to detect_yields; summary.json and /taps/sliding_fraction must hold its F."""
    syn, _, _ = synthetic
    s = syn_run.load_summary(syn.root)
    by_tap = {t["index"]: t["sliding_fraction"] for t in s["taps"]}
    period = np.array([syn.spec.window[0] * syn_run.D, np.inf, np.inf])
    with h5py.File(syn.root / "run.h5") as h5:
        column = dict(zip(h5["taps/index"][()].tolist(), h5["taps/sliding_fraction"][()],
                          strict=True))

        def state(tap):
            g = h5[f"states/{tap:06d}"]
            pairs = {k: g["pairs"][k][()] for k in g["pairs"]}
            return ContactState(g["particles/id"][()], g["particles/position"][()],
                                g["particles/radius"][()], pairs, None, period=period)

        for tap in _gentle_taps_with_both_states(syn.spec):
            F = detect_yields(state(tap - 1), state(tap), syn_run.MATERIAL).yield_fraction
            assert by_tap[tap] == pytest.approx(F, abs=1e-12)
            assert column[tap] == pytest.approx(F, abs=1e-12)


def test_the_model_inputs_are_the_probing_stages_F_from_its_first_tap(synthetic):
    """dem_contacts: F is /taps/sliding_fraction of the gentle taps only, t_w counts the
    gentle taps before each (its first tap has t_w = 0), counted on the contacts before each
    tap; the force histograms' t_w are those of the kept states (the state before the first
    gentle tap: t_w = 0), each histogram holding every contact of its state up to 6 sigma0
    (the model's side is normalised on the same bins, so the cut is shared)."""
    syn, _, _ = synthetic
    spec = syn.spec
    with RunData(syn.root) as run:
        c, msgs = readers.dem_contacts(run, "gentle")
        taps = run.taps
        states = {t: run.state(t) for t in spec.kept_taps()}
        cut = float(c.force_edges[-1])  # 6 mean normal forces of the probing taps
        n_below = {t: int(np.sum(np.linalg.norm(s.read("pairs/force_normal"), axis=1) <= cut))
                   for t, s in states.items()}
    measured = _gentle_taps_with_both_states(spec)
    assert c.tw.tolist() == [t - spec.n_pre - 1 for t in measured]
    assert c.F.tolist() == pytest.approx([(syn.events[t]["lost"]) / syn.events[t]["n_before"]
                                          for t in measured], abs=1e-12)
    assert c.n_contacts.tolist() == [syn.events[t]["n_before"] for t in measured]
    assert c.mu == syn_run.MU
    assert np.asarray(c.force_tw).tolist() == list(spec.kept_tw)
    assert [int(row.sum()) for row in c.force_counts] == [
        n_below[spec.n_pre + t] for t in spec.kept_tw]
    assert cut == pytest.approx(6 * c.sigma0, rel=0.05)
    assert msgs == []
    # created fractions, compaction taps and NaN taps play no part
    assert "created_fraction" in taps and np.isnan(taps["sliding_fraction"]).sum() > 0


def test_fit_recovers_the_trap_models_x(synthetic):
    """x = dsigma / (mu sigma0) from F(t_w) over 11 taps: the yield counts are F rounded to
    one contact in ~900 (1e-3 in F, 0.2-1 % of it), the only error put in; x moves F by
    d ln F / d ln x ~ 0.5-0.9 over these t_w, so x is good to ~0.5 %: 1 % is the tolerance.
    The first tap is compared with the closed form x ln(1 + 1/x), at the fitted x."""
    syn, _, out = synthetic
    trap = out["trap_model"]
    x = syn.spec.x
    assert trap["dsigma_over_sigma0"] == pytest.approx(x, rel=0.01)
    lo, hi = trap["dsigma_over_sigma0_ci95"]
    assert lo <= x <= hi
    first = trap["first_tap"]
    xf = trap["dsigma_over_sigma0"]
    assert first["t_w"] == 0
    assert first["F_first_model"] == pytest.approx(xf * math.log1p(1 / xf), rel=1e-12)
    ev = syn.events[syn.spec.n_pre + 1]
    assert first["F_first_dem"] == pytest.approx(ev["lost"] / ev["n_before"], abs=1e-12)
    assert first["F_first_dem"] == pytest.approx(float(syn.spec.F([0])[0]), abs=1e-3)


def test_fit_recovers_alpha_beta_and_tau(synthetic):
    """The speckle's msd is exact to the realisation (the probe's affine subspace moves with
    nanometre displacements: ~1e-4 of the msd), and the stretched exponentials and the power
    law are the fitted functions themselves: alpha and beta come back to 1e-6 (seen); 0.1 %
    is the tolerance, and tau(t_w) = A t_w^beta at every t_w to 0.1 %."""
    syn, _, out = synthetic
    spec = syn.spec
    assert out["alpha"]["value"] == pytest.approx(spec.alpha, rel=1e-3)
    assert out["beta"]["value"] == pytest.approx(spec.beta, rel=1e-3)
    lo, hi = out["beta"]["ci95"]
    assert lo <= spec.beta <= hi
    tab = out["tau"]
    # every kept t_w with three later states has a fit, t_w = 0 (tau(0) = A) included
    assert tab["t_w"] == list(spec.kept_tw[:-3])
    for tw, tau, a in zip(tab["t_w"], tab["tau"], tab["alpha"], strict=True):
        assert tau == pytest.approx(spec.A * max(tw, 1) ** spec.beta, rel=1e-3), tw
        assert a == pytest.approx(spec.alpha, rel=1e-3)
    # beta without the tau beyond their longest lag: the same law, over those t_w
    within = out["beta_within_lags"]
    beyond = [tw for tw, tau, lag in zip(tab["t_w"], tab["tau"], tab["max_lag"], strict=True)
              if tau > lag]
    assert within["t_w_left_out"] == beyond
    assert within["value"] == pytest.approx(spec.beta, rel=1e-3)
    with h5py.File(syn.root / "run.h5") as h5:
        g, tw, lag = h5["fit/g"][()], h5["fit/t_w"][()], h5["fit/lag"][()]
    assert np.max(np.abs(g - spec.g(tw, lag))) < 1e-4
    assert out["probe"]["n_particles_min"] == len(syn.probe_ids)


def test_fit_recovers_the_compaction_law_and_phi_s(synthetic):
    """phi(n) of the strong taps is Knight's law itself: its four parameters come back to
    1e-6 (seen 1e-10; 1e-4 is the tolerance, and 1 % of phi_f is 0.006); phi_s is phi after
    the last strong tap, exactly."""
    syn, _, out = synthetic
    spec = syn.spec
    comp = out["compaction"]
    assert comp["taps"] == "strong taps before the probing stage"
    assert comp["n_taps"] == spec.n_pre and comp["n_range"] == [1, spec.n_pre]
    for name, value in zip(("phi_f", "dphi", "B", "n0"), spec.knight, strict=True):
        assert comp["knight"][name] == pytest.approx(value, rel=1e-4), name
    assert out["phi_s"] == pytest.approx(float(fits.knight_law(spec.n_pre, *spec.knight)),
                                         rel=1e-12)
    # the gauge is named, and a gauge the tap table lacks is None, not a guess
    assert out["phi_s_gauge"] == "phi_bulk"
    assert out["phi_s_by_gauge"] == {"phi_bulk": out["phi_s"], "phi_surface": None,
                                     "phi_com": None}


def test_dem_contacts_refuses_a_fraction_above_one_and_counts_without_the_column(synthetic,
                                                                                   tmp_path):
    """A sliding_fraction > 1 (an analysis from before F counted each old contact once) is
    refused; without /taps/n_contacts F is counted on the mean pair count of the kept states."""
    import shutil

    syn, _, _ = synthetic
    root = tmp_path / "copy"
    shutil.copytree(syn.root, root)
    with h5py.File(root / "run.h5", "r+") as h5:
        del h5["taps/n_contacts"]
        mean_pairs = np.mean([len(h5[f"states/{k}/pairs/id_i"]) for k in h5["states"]])
    with RunData(root) as run:
        c, msgs = readers.dem_contacts(run, "gentle")
    assert c.n_contacts == pytest.approx(np.full(len(c.F), mean_pairs))
    assert msgs == ["F counted on the mean number of pair contacts of the kept states"]
    with h5py.File(root / "run.h5", "r+") as h5:
        f = h5["taps/sliding_fraction"][()]
        f[np.isfinite(f).nonzero()[0][0]] = 1.2
        h5["taps/sliding_fraction"][...] = f
    with RunData(root) as run, pytest.raises(DataError, match="exceeds 1"):
        readers.dem_contacts(run, "gentle")


@pytest.mark.liggghts
def test_summary_F_equals_detect_yields_on_a_real_tiny_run(tiny_run, tmp_path):
    """The same independent path on real LIGGGHTS output (the shipped tiny protocol, whose
    gentle taps slide contacts as well as break them): every F in summary.json is
    detect_yields' on the two states around its tap, read from run.h5 with h5py, with the
    modulus and friction of params.json."""
    import json
    import shutil

    root = tmp_path / "tiny"
    shutil.copytree(tiny_run, root, symlinks=True)
    analyze_run(root, figures=False)
    s = json.loads((root / "summary.json").read_text())
    beads = json.loads((root / "params.json").read_text())["scene"]["beads"]
    from taplab.analysis.contacts import Material

    material = Material(beads["youngs_modulus_pa"], beads["poisson_ratio"], beads["friction"])
    with RunData(root) as run:
        period = run.periods()
    checked = 0
    with h5py.File(root / "run.h5") as h5:
        kept = sorted(int(k) for k in h5["states"])

        def state(tap):
            g = h5[f"states/{tap:06d}"]
            if "pairs" not in g:
                return None
            cols = {k: {n: g[k][n][()] for n in g[k]} for k in ("pairs", "walls") if k in g}
            return ContactState(g["particles/id"][()], g["particles/position"][()],
                                g["particles/radius"][()], cols["pairs"], cols.get("walls"),
                                period=period)

        for row in s["taps"]:
            tap = row["index"]
            before = state(tap - 1) if tap - 1 in kept else None
            after = state(tap) if tap in kept else None
            if before is None or after is None:
                assert row["sliding_fraction"] is None, tap
                continue
            ev = detect_yields(before, after, material)
            assert row["sliding_fraction"] == pytest.approx(ev.yield_fraction, abs=1e-12), tap
            checked += 1
    assert checked >= 3  # the gentle taps

