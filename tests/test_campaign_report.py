"""A campaign's report: its numbers on packs built by the test, and from a committed ledger."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from taplab.analysis import dws
from taplab.analysis.pipeline import campaign_report as cr
from taplab.analysis.pipeline.campaign_packs import CellRecords, pack_of_record, speckle_again
from taplab.analysis.pipeline.packs import pack_of_rows, with_fit
from taplab.workflow import campaign as cp
from taplab.workflow import ledger
from taplab.workflow.cli import main

DATA = Path(__file__).parent / "data"


def _pack(k: int, beta: float, alpha: float, F: float, passed: bool = True,
          tau0: float = 2.0):
    """A pack whose tau = tau0 t_w^beta, F constant, the controls' verdict given."""
    rows = [{"index": i, "stage": "gentle", "sliding_fraction": F,
             "sliding_fraction_by_slip_m": {"1e-09": F / 2}} for i in range(1, 81)]
    tw = [1, 2, 5, 10, 20, 50, 70]
    fit = {"beta": {"value": beta}, "alpha": {"value": alpha},
           "tau": {"t_w": tw, "tau": [tau0 * t**beta for t in tw],
                   "tau_err": [0.1 * tau0 * t**beta for t in tw]},
           "beta_within_lags": {"value": beta, "t_w_left_out": [70] if k == 1 else []},
           "beta_by_decade": [{"t_w_range": [1, 10], "value": beta + 0.1},
                              {"t_w_range": [10, 100], "value": beta - 0.1}],
           "controls": {"passed": passed}, "trap_model": {"dsigma_over_sigma0": 0.5}}
    p = pack_of_rows(rows, None, "gentle", {}, status="complete", n_particles=238,
                     replica=k, label=f"pack={k}")
    return with_fit(p, fit, None, None, 1000 + k)


EMPTY = CellRecords("x", [], [], [], None, {})


def test_a_cell_is_its_passing_packs_mean_and_sem():
    betas, alphas = [1.0, 1.2, 1.4], [0.7, 0.8, 0.9]
    packs = [_pack(k + 1, b, a, 0.3) for k, (b, a) in enumerate(zip(betas, alphas,
                                                                     strict=True))]
    packs.append(_pack(4, 5.0, 5.0, 0.3, passed=False))  # fails a control: left out
    cell = cp.Cell(name="base", protocol="tiny", packs=4)
    block = cr.cell_block(cell, EMPTY, packs)
    sem = np.std(betas, ddof=1) / math.sqrt(3)
    assert (block["n_packs"], block["n_passing"], block["failed"]) == (4, 3, [4])
    assert block["beta_mean"] == pytest.approx(1.2, abs=1e-12)
    assert block["beta_sem"] == pytest.approx(sem, abs=1e-12)
    assert block["alpha_mean"] == pytest.approx(0.8, abs=1e-12)
    assert block["all_packs"]["beta_mean"] == pytest.approx(np.mean([*betas, 5.0]))
    assert [d["mean"] for d in block["beta_by_decade"]] == pytest.approx([1.3, 1.1])
    # no tau beyond its longest lag in these fits: beta within the lags is the fits' own
    assert block["beta_within_lags_mean"] == pytest.approx(1.2, abs=1e-12)
    assert block["beta_within_lags_left_out"] == {"1": 1, "2": 0, "3": 0}
    # tau at t_w = 10, the mean of the three packs' 2 * 10^beta
    i = block["tau"]["t_w"].index(10.0)
    assert block["tau"]["mean"][i] == pytest.approx(np.mean([2 * 10**b for b in betas]))
    # F constant in time: no lever arm for tau ~ 1/F (the exponent is not measured)
    assert block["tau_vs_F"]["F"]["gamma"] is None


def test_a_knob_is_its_paired_differences_over_the_packs_both_pass():
    base = {k: _pack(k, b, 0.8, 0.30) for k, b in ((1, 1.0), (2, 1.2), (3, 1.4), (4, 1.1))}
    knob = {1: _pack(1, 1.1, 0.85, 0.32), 2: _pack(2, 1.25, 0.85, 0.33),
            3: _pack(3, 1.6, 0.75, 0.31), 4: _pack(4, 9.0, 0.8, 0.5, passed=False)}
    cell = cp.Cell(name="dt0.3", protocol="tiny", base="base", packs=4)
    p = cr.paired_block(cell, EMPTY, CellRecords("base", [], [], [], None, {}),
                        {"dt0.3": knob, "base": base})
    d_beta = [0.1, 0.05, 0.2]
    assert (p["n_pairs"], p["packs"], p["pairs_any_verdict"]) == (3, [1, 2, 3], 4)
    assert p["d_beta_mean"] == pytest.approx(np.mean(d_beta), abs=1e-12)
    assert p["d_beta_sem"] == pytest.approx(np.std(d_beta, ddof=1) / math.sqrt(3), abs=1e-12)
    assert p["d_alpha_mean"] == pytest.approx(np.mean([0.05, 0.05, -0.05]), abs=1e-12)
    assert p["d_F_late_mean"] == pytest.approx(np.mean([0.02, 0.03, 0.01]), abs=1e-12)
    assert p["d_F1nm_late_mean"] == pytest.approx(np.mean([0.01, 0.015, 0.005]), abs=1e-12)
    want = np.mean([2 * 50**b1 - 2 * 50**b0 for b1, b0 in ((1.1, 1.0), (1.25, 1.2),
                                                          (1.6, 1.4))])
    assert p["d_tau50_mean"] == pytest.approx(want, rel=1e-9)
    assert p["d_ln_tau10_mean"] == pytest.approx(np.mean(d_beta) * math.log(10), rel=1e-9)
    # dF = 0.02 ± 0.0058 over 3 pairs: t-interval [-0.005, 0.045] holds 0; dF(> 1 nm) is half
    assert p["d_F_late_resolved"] is False and len(p["d_F_late_ci95"]) == 2
    assert "resolved (95 % t-interval excludes 0): none" in cr.describe(
        {"campaign": "x", "n_records": 0, "ledger": "l", "cells": [], "paired": [p]})[1]


LEDGER = DATA / "ledger"
CAMPAIGN = str(DATA / "campaign" / "tiny.toml")


def test_the_committed_ledger_reads_and_reports(tmp_path, capsys):
    """The report needs nothing but the committed records (no run directory)."""
    records = ledger.read_records(LEDGER, "tiny")
    assert sorted((r.cell, r.pack) for r in records) == [
        ("base", 1), ("base", 2), ("dt0.3", 1), ("dt0.3", 2)]
    assert main(["campaign", "report", CAMPAIGN, "--ledger", str(LEDGER), "--out",
                 str(tmp_path / "rep"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for c in out["cells"]:
        assert set(c) >= {"name", "n_packs", "n_passing", "beta_mean", "beta_sem",
                          "alpha_mean", "alpha_sem"}
    for p in out["paired"]:
        assert set(p) >= {"cell", "base", "n_pairs", "d_beta_mean", "d_beta_sem",
                          "d_alpha_mean", "d_alpha_sem", "cost_ratio"}
    base = next(c for c in out["cells"] if c["name"] == "base")
    recs = [r for r in records if r.cell == "base"]
    # F per pack straight from the records' per-tap tables, averaged by the test itself
    per_pack = [np.mean([t["sliding_fraction"] for t in r.data["taps"]
                         if t["stage"] == "gentle" and t["sliding_fraction"] is not None])
                for r in recs if r.controls_passed]
    if per_pack:
        assert base["F_avg_mean"] == pytest.approx(np.mean(per_pack), rel=1e-12)
    betas = [r.data["fit"]["beta"]["value"] for r in recs if r.controls_passed]
    if all(b is not None for b in betas) and betas:
        assert base["beta_mean"] == pytest.approx(np.mean(betas), rel=1e-12)
    assert {f.split("/")[-1] for f in out["figures"]} >= {
        "campaign_tau_tw.png", "campaign_exponents.png", "campaign_paired.png"}
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "dt0.3 − base" in page and "data:image/png;base64," in page


def test_a_record_is_the_same_pack_as_its_run_gave():
    (rec,) = [r for r in ledger.read_records(LEDGER, "tiny") if r.cell == "base"
              and r.pack == 1]
    pack = pack_of_record(rec)
    assert pack.replica == 1 and pack.seed == rec.data["seed"]
    assert pack.F.size == 20 and pack.speckle is not None  # the control state precedes tap 1
    assert pack.speckle.tau_table()["t_w"] == rec.data["fit"]["tau"]["t_w"]
    np.testing.assert_allclose(pack.speckle.tau_table()["tau"], rec.data["fit"]["tau"]["tau"],
                               rtol=1e-9)


def test_another_probe_is_computed_from_the_records_states(tmp_path, capsys):
    """--probe-*: every pack's speckle again from its float32 states, the controls kept."""
    assert main(["campaign", "report", CAMPAIGN, "--ledger", str(LEDGER), "--out",
                 str(tmp_path), "--json", "--probe-height", "0.5", "--probe-thickness", "20",
                 "--wall-margin", "0.5"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["probe"] == {"relative_height": 0.5, "thickness_d": 20.0, "wall_margin_d": 0.5}
    probe = dws.ProbeVolume(0.5, 20.0, 0.5)
    base = next(c for c in out["cells"] if c["name"] == "base")
    for m in base["members"]:
        (rec,) = [r for r in ledger.read_records(LEDGER, "tiny")
                  if r.cell == "base" and r.pack == m["replica"]]
        res = speckle_again(rec, probe=probe)
        want = None if res.power_law is None else res.power_law["beta"]
        assert m["beta"] == (pytest.approx(want, rel=1e-12) if want is not None else None)
        assert m["controls_passed"] == rec.controls_passed
        # the whole window holds more beads than the shipped slab
        assert res.n_particles.max() > rec.arrays()["speckle/n_particles"].max()


@pytest.mark.parametrize(("option", "value"), [("--probe-height", "1.5"),
                                               ("--probe-thickness", "-1"),
                                               ("--wall-margin", "-2")])
def test_a_bad_probe_exits_2_naming_it(tmp_path, capsys, option, value):
    assert main(["campaign", "report", CAMPAIGN, "--ledger", str(LEDGER), "--out",
                 str(tmp_path), option, value]) == 2
    assert option in capsys.readouterr().err


def test_a_pair_counts_only_if_its_shared_stages_gave_the_same_taps(tmp_path):
    """The knob's pack K must start from the base's pack K: equal stage keys, equal taps."""
    rows = [{"index": 1, "stage_index": 1, "phi_bulk": 0.6}, {"index": 2, "stage_index": 2,
                                                               "phi_bulk": 0.61}]
    base = ledger.Record(tmp_path / "b.json", {"stage_keys": ["a", "b", "c"], "taps": rows})
    same = ledger.Record(tmp_path / "k.json", {"stage_keys": ["a", "b", "x"],
                                                "taps": [rows[0], {**rows[1], "phi_bulk": 0.7}]})
    other = ledger.Record(tmp_path / "o.json", {"stage_keys": ["a", "b", "x"],
                                                 "taps": [{**rows[0], "phi_bulk": 0.59}, rows[1]]})
    assert cr.shared_prefix_agrees(same, base)  # stage 2 is the knob's own: it may differ
    assert not cr.shared_prefix_agrees(other, base)


def test_alpha_on_fewer_than_three_decays_is_flagged():
    # the loose fig3 member: a pack's alpha from 2 fitted decays has a 95 % interval of +-2
    from types import SimpleNamespace

    packs = [SimpleNamespace(replica=1, fit={"alpha": {"value": 1.5, "n": 2}}),
             SimpleNamespace(replica=2, fit={"alpha": {"value": 1.4, "n": 26}}),
             SimpleNamespace(replica=3, fit={"alpha": {"value": None, "n": 0}}),
             SimpleNamespace(replica=4, fit=None)]
    assert cr.few_t_w(packs) == {"1": 2}


def test_alpha_without_the_packs_on_few_decays():
    packs = [_pack(k, 1.0, a, 0.3) for k, a in ((1, 0.7), (2, 0.9), (3, 3.0))]
    packs[2].fit["alpha"]["n"] = 2  # pack 3's alpha from two decays only
    for p in packs[:2]:
        p.fit["alpha"]["n"] = 5
    block = cr.cell_block(cp.Cell(name="c", protocol="tiny", packs=3), EMPTY, packs)
    assert block["alpha_on_few_t_w"] == {"3": 2}
    assert block["alpha_mean"] == pytest.approx(np.mean([0.7, 0.9, 3.0]), abs=1e-12)
    assert (block["alpha_well_fitted_mean"], block["alpha_well_fitted_n"]) == (
        pytest.approx(0.8, abs=1e-12), 2)
    # t(0.975, 2 packs) = 12.706: the interval of a mean over two packs is wide
    assert block["alpha_well_fitted_ci95"] == pytest.approx(
        [0.8 - 12.7062 * 0.1, 0.8 + 12.7062 * 0.1], abs=1e-4)
