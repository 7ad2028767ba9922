"""Pack-to-pack statistics on synthetic numbers whose mean and error are known (fast), and
the replica-set fit on synthetic runs without LIGGGHTS (slow: real aging fits): every replica
fitted, the set's fit.json holding means and sems of the replicas' own numbers, a replica that
cannot be fitted left out and counted; a sweep of replica sets; the set's report page."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from taplab.analysis import replica_stats as rs
from taplab.analysis.pipeline import report
from taplab.workflow import replicas, sweeps
from taplab.workflow.cli import main
from taplab.workflow.errors import InputError

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import paired  # benchmarks/ is a directory of scripts, not a package
from synthetic_run import log_aging_states

D = 45e-6
N_BEADS = 2000
BOX = np.array([[0.0, 12 * D], [0.0, 8 * D], [0.0, 30 * D]])


# ------------------------------------------------------------------------- statistics


def test_spread_is_the_mean_and_std_ddof1_over_sqrt_n():
    s = rs.spread([1.0, 2.0, 3.0, 4.0])
    assert s.mean == 2.5 and s.n == 4 and s.missing == 0
    assert s.std == pytest.approx(math.sqrt(5 / 3), rel=1e-15)
    assert s.sem == pytest.approx(math.sqrt(5 / 3) / 2, rel=1e-15)
    assert s.keys("F") == {"F_mean": 2.5, "F_sem": s.sem, "F_n": 4}


def test_a_pack_without_a_value_is_left_out_and_counted():
    s = rs.spread([1.0, None, 3.0, float("nan"), float("inf")])
    assert (s.mean, s.n, s.missing) == (2.0, 2, 3)
    assert s.sem == pytest.approx(1.0, rel=1e-15)  # std([1, 3], ddof=1) = sqrt(2), / sqrt(2)
    one = rs.spread([None, 0.7])
    assert (one.mean, one.sem, one.std, one.n, one.missing) == (0.7, None, None, 1, 1)
    assert rs.spread([None, None]) == rs.Spread(None, None, None, 0, 2)
    values = {"alpha": [0.8, None, 0.9], "F_avg": [0.1, 0.2, 0.3]}
    assert rs.missing(values) == {"alpha": 1}
    flat = rs.summarise(values)
    assert flat["alpha_n"] == 2 and flat["alpha_mean"] == pytest.approx(0.85)
    assert flat["F_avg_sem"] == pytest.approx(0.1 / math.sqrt(3))


def test_curve_spread_matches_packs_by_abscissa():
    # pack 2 lacks t_w = 2, pack 3 holds NaN at t_w = 0 and reaches t_w = 3 alone
    c = rs.curve_spread([[0, 1, 2], [0, 1], [0, 1, 2, 3]],
                        [[0.1, 0.2, 0.3], [0.3, 0.4], [np.nan, 0.6, 0.5, 0.9]])
    assert c.x.tolist() == [0, 1, 2, 3]
    assert c.n.tolist() == [2, 3, 2, 1]
    assert c.mean == pytest.approx([0.2, 0.4, 0.4, 0.9])
    assert c.sem[:3] == pytest.approx([0.1, 0.2 / math.sqrt(3), 0.1])
    assert np.isnan(c.sem[3])  # one pack: no error
    with pytest.raises(InputError, match="equal length"):
        rs.curve_spread([[0, 1]], [[0.1]])
    with pytest.raises(InputError, match="distinct"):
        rs.curve_spread([[1, 1]], [[0.1, 0.2]])


def test_paired_differences_cancel_the_pack_to_pack_scatter():
    rng = np.random.default_rng(4)
    packs = rng.normal(0.3, 0.05, 8)  # the pack's own scatter, 5 %
    noise = rng.normal(0.0, 0.002, 8)
    off = packs.tolist()
    on = (packs + 0.01 + noise).tolist()
    d = rs.paired_difference(on, off)
    assert d.n == 8 and d.mean == pytest.approx(0.01 + noise.mean(), rel=1e-12)
    assert d.sem == pytest.approx(np.std(noise, ddof=1) / math.sqrt(8), rel=1e-12)
    eff = paired.effect(on, off)
    assert eff["effect_mean"] == d.mean and eff["effect_sem"] == d.sem
    # unpaired, the packs' scatter would swamp the effect
    assert eff["unpaired_sem"] > 5 * eff["effect_sem"] and abs(eff["z"]) > 5
    on[2] = None
    assert paired.effect(on, off)["n_pairs"] == 7 and paired.effect(on, off)["n_left_out"] == 1
    with pytest.raises(InputError):
        rs.paired_difference([1.0], [1.0, 2.0])
    assert paired.pack_seeds(15485863, 3) == [replicas.seed_of(15485863, k) for k in (1, 2, 3)]
    assert "packs" in paired.describe("F", eff)


def test_paired_effect_of_two_fitted_sets_pairs_by_replica(tmp_path):
    for name, values in (("on", {1: 0.31, 2: 0.42, 3: 0.25}), ("off", {1: 0.30, 2: 0.40})):
        (tmp_path / name).mkdir()
        (tmp_path / name / "fit.json").write_text(json.dumps(
            {"replicas": len(values), "members": [{"replica": k, "F_avg": v}
                                                  for k, v in values.items()]}))
    eff = paired.effect_of_sets(tmp_path / "on", tmp_path / "off", "F_avg")
    assert eff["replicas"] == [1, 2, 3] and eff["n_pairs"] == 2 and eff["n_left_out"] == 1
    assert eff["effect_mean"] == pytest.approx(0.015)
    assert eff["effect_sem"] == pytest.approx(0.005)


# ---------------------------------------------------------------- synthetic replica sets


def _member(root: Path, seed: int, n_pre: int = 5, c: float = (8e-9) ** 2,
            tws=(0, 1, 2, 4, 8, 16, 32), F0: float = 0.05) -> Path:
    """A run directory whose probe ages logarithmically (tau ~ t_w), with F in summary.json.

    Gaussian increments whose mean-square displacement accumulates as c ln(1 + t_w / 1e-3)
    give tau proportional to t_w (the logarithmic-aging test of test_aging.py).
    """
    rng = np.random.default_rng(seed)
    lo, hi = BOX[:, 0], BOX[:, 1]
    x = lo + rng.random((N_BEADS, 3)) * (hi - lo)
    states = log_aging_states(x, tws, c, n_pre, rng)
    root.mkdir(parents=True)
    (root / "params.json").write_text("{}")
    n_taps = max(states)
    idx = np.arange(1, n_taps + 1)
    stage = np.array(["compact" if i <= n_pre else "gentle" for i in idx])
    # each pack its own level of F: F0 (1 + 0.1 seed) / (1 + t_w)
    tw = np.maximum(idx - n_pre - 1, 0)
    F = np.where(stage == "gentle", F0 * (1 + 0.1 * seed) / (1 + tw), np.nan)
    with h5py.File(root / "run.h5", "w") as h5:
        h5.attrs["box"] = BOX
        t = h5.create_group("taps")
        t["index"] = idx
        t["stage"] = np.array(stage, dtype=object)
        t["phi_bulk"] = 0.60 + 0.01 * np.log1p(idx) + 0.001 * seed
        t["sliding_fraction"] = F
        for tap, pos in states.items():
            g = h5.create_group(f"states/{tap:06d}")
            g.attrs["tap"] = tap
            g.attrs["stage"] = "compact" if tap <= n_pre else "gentle"
            p = pos.copy()
            p[:, 0] = np.mod(p[:, 0], BOX[0, 1])
            g["particles/id"] = np.arange(1, len(p) + 1)
            g["particles/position"] = p
            g["particles/radius"] = np.full(len(p), D / 2)
    taps = [{"index": int(i), "stage": str(s), "steps": 1000,
             "sliding_fraction": None if not np.isfinite(f) else float(f)}
            for i, s, f in zip(idx, stage, F, strict=True)]
    (root / "summary.json").write_text(json.dumps(
        {"status": "complete", "n_particles": N_BEADS, "taps": taps}))
    return root


def _replica_set(root: Path, seeds=(1, 2, 3), short: int | None = None, **kw) -> Path:
    root.mkdir(parents=True)
    (root / "replicas.json").write_text(json.dumps(
        {"replicas": len(seeds), "protocol": "synthetic",
         "members": [{"replica": k, "seed": 100 + s, "dir": f"replica={k}"}
                     for k, s in enumerate(seeds, 1)]}))
    for k, s in enumerate(seeds, 1):
        # replica `short` keeps too few gentle states for a fit (its F still counts)
        tws = (0, 1, 2, 4) if k == short else (0, 1, 2, 4, 8, 16, 32)
        _member(root / f"replica={k}", seed=s, tws=tws, **kw)
    return root


@pytest.mark.slow  # seven aging fits of 2000-bead synthetic runs: ~20 s of CPU
def test_fit_of_a_replica_set_holds_the_means_and_sems_of_its_replicas(tmp_path, capsys):
    root = _replica_set(tmp_path / "set", short=3)
    assert replicas.is_set(root) and [p.name for p in replicas.runs(root)] == [
        "replica=1", "replica=2", "replica=3"]
    assert main(["fit", str(root)]) == 0
    assert "replica set: 3 packs" in capsys.readouterr().out
    out = json.loads((root / "fit.json").read_text())
    assert out["replicas"] == 3 and [m["replica"] for m in out["members"]] == [1, 2, 3]
    # F per tap: mean and sem of the three summaries' sliding_fraction, tap by tap
    per = [[t["sliding_fraction"] for t in json.loads(
        (root / f"replica={k}" / "summary.json").read_text())["taps"]
        if t["stage"] == "gentle"] for k in (1, 2, 3)]
    # replica 3's gentle stage ends after 4 taps: the later taps hold two packs
    assert out["F_t_w"] == list(range(32))
    assert out["F_n"] == [3] * 4 + [2] * 28
    for i in (0, 3, 4, 10, 31):
        v = [p[i] for p in per if i < len(p)]
        assert out["F_mean"][i] == pytest.approx(np.mean(v), rel=1e-13)
        assert out["F_sem"][i] == pytest.approx(np.std(v, ddof=1) / math.sqrt(len(v)),
                                                rel=1e-12)
    # phi_s: phi_bulk at the last strong tap (n = 5) of each pack
    phis = [0.60 + 0.01 * np.log1p(5) + 0.001 * s for s in (1, 2, 3)]
    assert out["phi_s_mean"] == pytest.approx(np.mean(phis), rel=1e-12)
    assert out["phi_s_sem"] == pytest.approx(np.std(phis, ddof=1) / math.sqrt(3), rel=1e-9)
    # replica 3 cannot be fitted: left out of alpha, beta, tau and x, and counted
    assert [m["replica"] for m in out["not_fitted"]] == [3]
    assert out["beta_n"] == 2 and out["missing"]["beta"] == 1
    betas = [m["beta"] for m in out["members"][:2]]
    assert out["beta_mean"] == pytest.approx(np.mean(betas), rel=1e-12)
    assert out["beta_sem"] == pytest.approx(np.std(betas, ddof=1) / math.sqrt(2), rel=1e-12)
    assert out["x_n"] == 2 and out["members"][2]["fitted"] is False
    assert out["members"][2]["F_avg"] is not None  # its F still counts
    assert out["tau_t_w"] and all(n == 2 for n in out["tau_n"])
    for k in (1, 2):
        assert (root / f"replica={k}" / "fit.json").is_file()
    for f in out["figures"]:
        assert (root / f).stat().st_size > 1000
    assert {"figures/replicas_yield_fraction.png", "figures/replicas_fit_tau_tw.png",
            "figures/replicas_compaction.png"} == set(out["figures"])

    page = report.write_report(root, scenes=False).read_text()
    assert "Pack-to-pack numbers" in page and "replica=3 not fitted" in page
    assert len(list(report.embedded_images(page))) == 3
    assert f"{out['F_avg_mean']:.4g}" in page


def test_a_replica_set_whose_replicas_have_neither_F_nor_a_fit_is_refused(tmp_path, capsys):
    root = tmp_path / "set"
    root.mkdir()
    (root / "replicas.json").write_text(json.dumps({"replicas": 2, "members": []}))
    assert main(["fit", str(root)]) == 2
    assert "at least one replica run" in capsys.readouterr().err
    assert main(["fit", str(root), "--compare", str(tmp_path)]) == 2


@pytest.mark.slow  # four replica fits and the sweep's figures: ~25 s of CPU
def test_fit_of_a_sweep_of_replica_sets_uses_their_means(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    _replica_set(sweep / "taps=5", seeds=(1, 2), n_pre=5)
    _replica_set(sweep / "taps=40", seeds=(3, 4), n_pre=40, c=(1e-8) ** 2)
    assert [p.name for p in sweeps.replica_sets(sweep)] == ["taps=5", "taps=40"]
    assert sweeps.members(sweep) == []
    assert main(["fit", str(sweep)]) == 0
    printed = capsys.readouterr().out
    assert "taps=40 (2 packs)" in printed
    out = json.loads((sweep / "fit.json").read_text())
    assert [r["label"] for r in out["members"]] == ["taps=5", "taps=40"]
    for r in out["members"]:
        own = json.loads((sweep / r["label"] / "fit.json").read_text())
        assert r["replicas"] == 2
        for key, name in (("phi_s", "phi_s"), ("beta", "beta"), ("dsigma_over_sigma0", "x")):
            assert r[key] == own[f"{name}_mean"] and r[f"{key}_sem"] == own[f"{name}_sem"]
        assert r["tau_at_tw"] == own["tau_at_tw_mean"]
    assert {"figures/fit_exponents.png", "figures/fit_compaction.png"} <= set(out["figures"])


def test_analyze_of_a_sweep_of_replica_sets_tries_every_replica(tmp_path, capsys):
    for member in ("taps=0", "taps=5"):
        (tmp_path / member).mkdir()
        (tmp_path / member / "replicas.json").write_text(json.dumps({"replicas": 2}))
        for k in (1, 2):
            run = tmp_path / member / f"replica={k}"
            run.mkdir()
            (run / "params.json").write_text("{}")  # a replica that never ran
    assert main(["analyze", str(tmp_path), "--no-figures"]) == 2
    out = capsys.readouterr().out
    assert out.count("not analysed") == 4 and out.count("sem over 0 of 2 packs") == 2
    assert main(["analyze", str(tmp_path / "taps=5"), "--no-figures"]) == 2
    assert "taps=5/replica=2" in capsys.readouterr().out
