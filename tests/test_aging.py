"""Aging analysis on synthetic runs whose answer is known."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from synthetic_run import log_aging_states
from taplab.analysis import aging, dws, fits
from taplab.analysis.pipeline.fit import analyse_aging
from taplab.workflow.errors import InputError

D = 45e-6
BOX = np.array([[0.0, 12 * D], [0.0, 8 * D], [0.0, 30 * D]])


def _write_run(path, states, n_pre=5, stage="gentle", box=BOX):
    """A run.h5 in the layout of taplab.workflow.layout: ``n_pre`` strong taps, then gentle.

    ``states`` maps the tap index to an (n, 3) array of unwrapped positions.
    """
    n_taps = max(states)
    with h5py.File(path, "w") as h5:
        h5.attrs["box"] = box
        t = h5.create_group("taps")
        idx = np.arange(1, n_taps + 1)
        t["index"] = idx
        t["stage"] = np.array(["compact" if i <= n_pre else stage for i in idx], dtype=object)
        t["phi_bulk"] = 0.60 + 0.01 * np.log1p(idx)
        for tap, pos in states.items():
            g = h5.create_group(f"states/{tap:06d}")
            g.attrs["tap"] = tap
            g.attrs["stage"] = "compact" if tap <= n_pre else stage
            p = pos.copy()
            p[:, 0] = np.mod(p[:, 0] - box[0, 0], box[0, 1] - box[0, 0]) + box[0, 0]
            n = len(p)
            g["particles/id"] = np.arange(1, n + 1)[::-1]  # not sorted: the reader must sort
            g["particles/position"] = p[::-1]
            g["particles/radius"] = np.full(n, D / 2)


def _lattice_pack(seed=0, n=6000):
    rng = np.random.default_rng(seed)
    lo, hi = BOX[:, 0], BOX[:, 1]
    return lo + rng.random((n, 3)) * (hi - lo)


def test_rigid_motion_of_the_whole_pack_gives_g_one(tmp_path):
    x0 = _lattice_pack()
    # A rotation about x (the periodic direction) and translations: the only rigid motions
    # a pack periodic in x can make; any rotation mixing x would tear the periodic images.
    c, s = np.cos(2e-4), np.sin(2e-4)
    rot = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    taps = [5, 6, 8, 12, 20, 36, 68]
    states = {t: (x0 - x0.mean(0)) @ np.linalg.matrix_power(rot, k).T + x0.mean(0)
              + [3e-7 * k, 0.0, -1e-8 * k] for k, t in enumerate(taps)}
    _write_run(tmp_path / "run.h5", states)
    res = analyse_aging(tmp_path)
    # Rigid motion is removed exactly by the affine fit: g = 1 to round-off (positions
    # ~1e-3 m give residuals ~1e-19 m, X ~ 1e-24).
    assert res.g.size == len(taps) * (len(taps) - 1) // 2
    assert np.max(np.abs(res.g - 1.0)) < 1e-12
    assert res.period_x == pytest.approx(12 * D)


def test_logarithmic_aging_gives_tau_proportional_to_tw(tmp_path):
    # Independent Gaussian increments with a mean-square displacement accumulated as
    # M(s) = c ln(1 + s/s0): between t_w and t_w + t it is c ln(1 + t/(t_w + s0)), a function
    # of t/(t_w + s0) alone, so tau(t_w) = K (t_w + s0): beta = 1 exactly for t_w >> s0.
    rng = np.random.default_rng(3)
    x0 = _lattice_pack(seed=1)
    n_pre, s0 = 5, 1e-3
    c = (8e-9) ** 2  # m^2: decorrelation (~8.5 nm rms at L/l* = 15) near t ~ t_w
    tws = [0, 1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024, 2048, 4096]
    states, x, M_prev = {}, x0.copy(), 0.0
    for tw in tws:
        M = c * np.log1p(tw / s0)
        x = x + rng.normal(0.0, np.sqrt((M - M_prev) / 3), x.shape)
        M_prev = M
        states[n_pre + tw] = x
    _write_run(tmp_path / "run.h5", states, n_pre=n_pre)
    res = analyse_aging(tmp_path)
    assert res.stage == "gentle"
    assert sorted(set(res.tw.tolist())) == tws[:-1]
    # The probe holds ~6000 * 6/30 * (4/8) = 600 beads: the msd is sampled to ~3 %, and g
    # compared with the slab formula of the imposed msd must agree within 5 sampling errors.
    X_true = dws.Optics().k0 ** 2 * c * np.log((res.tw + res.lag + s0) / (res.tw + s0))
    g_true = dws.intensity_correlation(X_true)
    assert np.all(np.abs(res.g - g_true) <= 5 * res.g_err + 1e-9)
    assert res.n_particles.min() > 400
    # beta = 1 up to the different lag windows of each t_w (fewer lags at late t_w): 0.05.
    assert res.power_law is not None
    assert res.power_law["beta"] == pytest.approx(1.0, abs=0.05)


def test_known_tau_alpha_beta_recovered_by_fit_aging():
    # g(t_w, t) = exp(-(t/(A t_w^beta))^alpha) on a log grid of kept states with 1 % noise.
    rng = np.random.default_rng(9)
    A, beta, alpha, noise = 3.0, 1.2, 0.8, 0.01
    kept = np.unique(np.round(np.logspace(0, 4, 26))).astype(int)
    tw, lag = [], []
    for i, a in enumerate(kept):
        for b in kept[i + 1:]:
            tw.append(a)
            lag.append(b - a)
    tw, lag = np.array(tw), np.array(lag)
    g = fits.stretched_exponential(lag, A * tw.astype(float) ** beta, alpha)
    g = g + rng.normal(0, noise, g.size)
    z = np.zeros(g.size)
    res = aging.AgingResult("gentle", dws.Optics(), dws.ProbeVolume(), "gaussian", tw, lag, g,
                            np.full(g.size, noise), z, z, z.astype(int), None)
    aging.fit_aging(res)
    # Per-t_w fits on >= 3 lags with 1 % noise: beta from ~20 values of tau over 4 decades is
    # good to ~0.02; 0.05 is > 2.5 sigma. The 95 % interval must contain the truth.
    b = res.power_law
    assert b["beta"] == pytest.approx(beta, abs=0.05)
    assert b.ci["beta"][0] <= beta <= b.ci["beta"][1]
    assert res.alpha["value"] == pytest.approx(alpha, abs=0.05)
    tab = res.tau_table()
    i = tab["t_w"].index(9)
    assert tab["tau"][i] == pytest.approx(A * 9**beta, rel=0.1)


def test_too_few_states_says_how_many_are_needed(tmp_path):
    x0 = _lattice_pack(n=500)
    _write_run(tmp_path / "run.h5", {5: x0, 6: x0, 7: x0, 9: x0})
    with pytest.raises(InputError, match=f">= {aging.MIN_STATES}") as err:
        analyse_aging(tmp_path)
    assert "kept_rest_states" in str(err.value) and "= 4" in str(err.value)


def test_unknown_stage_lists_the_known_ones(tmp_path):
    x0 = _lattice_pack(n=500)
    _write_run(tmp_path / "run.h5", {t: x0 for t in range(5, 12)})
    with pytest.raises(InputError, match="compact"):
        analyse_aging(tmp_path, stage="nope")


def _aging_member(root, n_pre, c, seed):
    """A run directory whose probe slab ages logarithmically (tau ~ t_w, see above)."""
    rng = np.random.default_rng(seed)
    states = log_aging_states(_lattice_pack(seed=seed, n=3000), [0, 1, 2, 4, 8, 16, 32, 64],
                              c, n_pre, rng)
    root.mkdir(parents=True)
    (root / "params.json").write_text("{}")
    _write_run(root / "run.h5", states, n_pre=n_pre)
    return root


def test_cli_fit_writes_fit_json_and_figures(tmp_path):
    """``taplab fit`` through the command line: the numbers it writes, not only their keys.

    The gentle taps' yield fractions are the trap model's own at x = 0.5, counted on 5000
    contacts a tap: the fit gives x back to the solver's accuracy (1e-6; 1e-3 is the
    tolerance), with the first tap's closed form on the model's side.
    """
    import json

    from taplab.analysis.trap.model import TrapModel
    from taplab.workflow.cli import main

    run = _aging_member(tmp_path / "run", n_pre=5, c=(8e-9) ** 2, seed=2)
    x = 0.5
    with h5py.File(run / "run.h5", "a") as h5:
        n = len(h5["taps/index"])
        gentle = np.asarray(h5["taps/stage"][()]).astype(str) == "gentle"
        F = np.full(n, np.nan)
        F[gentle] = TrapModel(x, 1.0, 1.0).solve(np.arange(gentle.sum(), dtype=float),
                                                   clock="taps").F
        h5["taps/sliding_fraction"] = F
        h5["taps/n_contacts"] = np.full(n, 5000.0)
    assert main(["fit", str(run)]) == 0
    out = json.loads((run / "fit.json").read_text())
    # tau ~ t_w exactly (see the logarithmic-aging test); 4 t_w > 0 with a decaying g over
    # 1.2 decades and ~370 probe beads leave ~0.1 of scatter on beta.
    assert out["beta"]["value"] == pytest.approx(1.0, abs=0.2)
    assert out["beta"]["ci95"][0] < out["beta"]["value"] < out["beta"]["ci95"][1]
    trap = out["trap_model"]
    assert trap["dsigma_over_sigma0"] == pytest.approx(x, rel=1e-3)
    assert trap["first_tap"]["F_first_dem"] == pytest.approx(x * np.log1p(1 / x), rel=1e-6)
    assert trap["paper_fit"]["reduced_chi2"] < 1e-3  # the model's own F: no misfit
    # phi_bulk = 0.60 + 0.01 ln(1 + n) (see _write_run) at the last strong tap
    assert out["phi_s"] == pytest.approx(0.60 + 0.01 * np.log1p(5), rel=1e-12)
    assert {"figures/fit_g_tw.png", "figures/fit_tau_tw.png", "figures/fit_compaction.png",
            "figures/fit_trap_model.png"} <= set(out["figures"])
    for f in out["figures"]:
        assert (run / f).stat().st_size > 1000
    with h5py.File(run / "run.h5") as h5:
        assert h5["fit/g"].attrs["units"] == "1"
        assert h5["fit/msd"].attrs["units"] == "m^2"


def _keys(obj) -> set[str]:
    """Every key of a JSON document, at any depth."""
    if isinstance(obj, dict):
        return set(obj) | {k for v in obj.values() for k in _keys(v)}
    if isinstance(obj, list):
        return {k for v in obj for k in _keys(v)}
    return set()


def test_cli_fit_writes_one_analysis_and_a_users_factor(tmp_path):
    """One analysis of the DEM's displacements, even for a run that records its softened and
    real moduli (earlier versions added a block with them rescaled by (E/E_real)^(2/3)); a
    factor given with --displacement-scale is applied and recorded."""
    import json

    from taplab.workflow.cli import main

    run = _aging_member(tmp_path / "run", n_pre=5, c=(8e-9) ** 2, seed=2)
    (run / "params.json").write_text(json.dumps(
        {"scene": {"beads": {"youngs_modulus_pa": 1e7, "youngs_modulus_real_pa": 6.3e10}}}))
    assert main(["fit", str(run), "--no-figures"]) == 0
    raw = json.loads((run / "fit.json").read_text())
    assert "hertz_rescaled" not in raw
    assert not [k for k in _keys(raw) if "hertz" in k.lower()]
    assert raw["displacement_scale"] == 1.0
    assert raw["beta"]["value"] == pytest.approx(1.0, abs=0.2)  # as in the test above
    assert main(["fit", str(run), "--no-figures", "--displacement-scale", "0.5"]) == 0
    half = json.loads((run / "fit.json").read_text())
    assert "hertz_rescaled" not in half and half["displacement_scale"] == 0.5
    for k in ("min", "median", "max"):  # the rms is linear in the factor
        assert half["rms_relative_displacement_m"][k] == pytest.approx(
            0.5 * raw["rms_relative_displacement_m"][k], rel=1e-9)


def test_cli_fit_refuses_the_dropped_hertz_scale(tmp_path, capsys):
    """--displacement-scale hertz was the (E/E_real)^(2/3) rescaling: refused, exit 2, with
    the option, the value, what is allowed and why; nothing is written. The run records both
    moduli, which that rescaling needed."""
    import json

    from taplab.workflow.cli import main

    run = _aging_member(tmp_path / "run", n_pre=5, c=(8e-9) ** 2, seed=2)
    (run / "params.json").write_text(json.dumps(
        {"scene": {"beads": {"youngs_modulus_pa": 1e7, "youngs_modulus_real_pa": 6.3e10}}}))
    assert main(["fit", str(run), "--displacement-scale", "hertz"]) == 2
    err = capsys.readouterr().err
    assert "--displacement-scale = 'hertz' is not allowed; expected a number > 0" in err
    assert "grows with E" in err and "docs/aging-analysis.md" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (run / "fit.json").exists() and not (run / "figures").exists()
    for bad in ("0", "-1", "nan", "inf"):
        assert main(["fit", str(run), "--no-figures", "--displacement-scale", bad]) == 2
        assert "--displacement-scale" in capsys.readouterr().err, bad


def test_cli_fit_too_few_states_exits_2(tmp_path, capsys):
    from taplab.workflow.cli import main

    run = tmp_path / "run"
    run.mkdir()
    x0 = _lattice_pack(n=500)
    _write_run(run / "run.h5", {5: x0, 6: x0, 8: x0})
    assert main(["fit", str(run)]) == 2
    err = capsys.readouterr().err
    assert f">= {aging.MIN_STATES}" in err and "kept_rest_states" in err


@pytest.mark.liggghts
def test_real_tiny_run_gentle_taps(tiny_run, capsys):
    """The shipped tiny protocol through LIGGGHTS: probe, unwrapping and the CLI's refusal."""
    from taplab.analysis.pipeline.readers import rest_states
    from taplab.workflow.cli import main
    from taplab.workflow.rundata import RunData

    with RunData(tiny_run) as run:
        states, taps, probing = rest_states(run), run.taps, run.probing_stage()
        period, periodic_y = run.window_size()[0], run.periodic()[1]
    stage, pairs = aging.waiting_times(states, taps, probing)
    # The weakest-amplitude stage is the probing one, even though a reset stage follows it.
    assert stage == "gentle" and pairs[0][0] == 0
    assert period == pytest.approx(5 * 45e-6) and periodic_y is False
    rows = aging.correlations(pairs, dws.Optics(), dws.ProbeVolume(), period)
    assert np.all((rows["g"] >= 0) & (rows["g"] <= 1))
    # Gentle taps must not rearrange the pack: one bead changing neighbours moves ~1 d, which
    # over the ~30 probe beads alone gives an rms of >= d/sqrt(30) ~ 0.18 d; a wrap missed by
    # the minimum image would give ~5 d / sqrt(30). 0.1 d lies below both; the median bead
    # moves ~0.0005 d, but a loose 5-diameter pile has rattlers still rolling when the
    # relaxation cap ends a tap (up to 0.2 d each), which alone gives up to ~0.05 d rms.
    assert np.all(np.sqrt(rows["msd"]) < 0.1 * 45e-6)
    assert np.all(rows["msd"] > 0)
    # 4 kept states in the probing stage: the fit refuses with the count it needs.
    assert main(["fit", str(tiny_run), "--no-figures"]) == 2
    assert f">= {aging.MIN_STATES}" in capsys.readouterr().err


def test_sweep_members_are_ordered_by_value(tmp_path):
    from taplab.workflow import sweeps

    for name in ("taps=40", "taps=5", "taps=120", "notes"):
        (tmp_path / name).mkdir()
    for name in ("taps=40", "taps=5", "taps=120"):
        (tmp_path / name / "params.json").write_text("{}")
    assert [p.name for p in sweeps.members(tmp_path)] == ["taps=5", "taps=40", "taps=120"]
    # a run directory is not a sweep, whatever it holds
    assert sweeps.members(tmp_path / "taps=5") == []


def test_cli_fit_of_a_sweep_fits_every_member_and_draws_them_together(tmp_path, capsys):
    import json

    from taplab.workflow.cli import main

    sweep = tmp_path / "sweep"
    _aging_member(sweep / "taps=40", n_pre=40, c=(1e-8) ** 2, seed=3)
    _aging_member(sweep / "taps=5", n_pre=5, c=(8e-9) ** 2, seed=2)
    short = sweep / "taps=80"
    short.mkdir()
    (short / "params.json").write_text("{}")
    x0 = _lattice_pack(n=500)
    _write_run(short / "run.h5", {81: x0, 82: x0, 84: x0}, n_pre=80)
    assert main(["fit", str(sweep)]) == 0
    out = json.loads((sweep / "fit.json").read_text())
    rows = out["members"]
    assert [r["label"] for r in rows] == ["taps=5", "taps=40"]
    # phi_bulk = 0.60 + 0.01 ln(1 + n) at the last strong tap (see _write_run)
    for r, n_pre in zip(rows, (5, 40), strict=True):
        assert r["phi_s"] == pytest.approx(0.60 + 0.01 * np.log1p(n_pre))
        # tau ~ t_w at both amplitudes of the random walk (as in the single-run test)
        assert r["beta"] == pytest.approx(1.0, abs=0.2)
        assert r["beta_ci95"][0] < r["beta"] < r["beta_ci95"][1]
        tab = json.loads((sweep / r["label"] / "fit.json").read_text())["tau"]
        assert tab["max_lag"] == [64 - tw for tw in tab["t_w"]]  # the stage ends at t_w = 64
        assert r["n_tau_beyond_longest_lag"] == sum(
            tau > lag for tau, lag in zip(tab["tau"], tab["max_lag"], strict=True))
        # tau is measured up to t_w = 8 (later ones lack lags): none at 10 or 100
        assert r["tau_at_tw"] == {"10": None, "100": None}
    # the member too short for a fit is named with the count it needs, not dropped silently
    assert [f["label"] for f in out["not_fitted"]] == ["taps=80"]
    assert f">= {aging.MIN_STATES}" in out["not_fitted"][0]["message"]
    assert {"figures/fit_tau_tw.png", "figures/fit_exponents.png",
            "figures/fit_compaction.png"} <= set(out["figures"])
    for f in out["figures"]:
        assert (sweep / f).stat().st_size > 1000
    assert (sweep / "taps=5" / "fit.json").is_file()
    assert main(["fit", str(sweep), "--compare", str(sweep / "taps=5")]) == 2
    assert "--compare" in capsys.readouterr().err


def test_tau_at_a_common_waiting_time_interpolates_a_power_law_exactly():
    from taplab.analysis.pipeline.packs import tau_at

    tab = {"t_w": [0, 1, 4, 16, 64], "tau": [3.0] + [2 * t**1.2 for t in (1, 4, 16, 64)]}
    assert tau_at(tab, 10) == pytest.approx(2 * 10**1.2, rel=1e-12)
    assert tau_at(tab, 100) is None  # no extrapolation beyond the measured t_w
    assert tau_at({"t_w": [0], "tau": [3.0]}, 10) is None  # t_w = 0 has no place on log axes


def test_analyze_of_a_sweep_tries_every_member_and_fails_at_the_end(tmp_path, capsys):
    from taplab.workflow.cli import main

    for name in ("taps=0", "taps=5"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "params.json").write_text("{}")  # a run that never ran
    assert main(["analyze", str(tmp_path), "--no-figures"]) == 2
    out = capsys.readouterr().out
    assert out.count("not analysed") == 2 and "taps=5" in out


def test_beta_by_decade_tells_growth_from_a_plateau():
    # tau = 2 t_w^1.2 up to t_w = 9, then flat at its t_w = 10 value; exact values, 5 % errors
    tw = np.array([1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 12, 15, 20, 30, 50, 70, 100, 150], float)
    tau = np.where(tw < 10, 2.0 * tw**1.2, 2.0 * 10**1.2)
    rows = aging.power_law_by_decade(tw, tau, 0.05 * tau)
    assert [(lo, hi) for lo, hi, _ in rows] == [(1, 10), (10, 100), (100, 1000)]
    (_, _, first), (_, _, second), (_, _, third) = rows
    assert first["beta"] == pytest.approx(1.2, abs=1e-9) and first.n == 9
    assert second["beta"] == pytest.approx(0.0, abs=1e-9) and second.n == 7
    assert third is None  # two t_w: too few for a power law with one degree of freedom
    # the one power law over everything is neither
    whole = fits.fit_power_law(tw, tau, 0.05 * tau)
    assert 0.2 < whole["beta"] < 1.0 and whole.reduced_chi2 > 10
    assert aging.power_law_by_decade([], [], []) == []


def test_beta_within_lags_leaves_out_the_extrapolated_tau():
    # tau = 3 t_w^0.5 (exact, 5 % errors) within the lags; at the two last t_w the fit gave
    # tau beyond the longest lag, on a steeper law: beta over all t_w follows them, the fit
    # within the lags does not
    tw = np.array([1, 2, 4, 8, 16, 32, 64, 100], float)
    tau = 3.0 * tw**0.5
    tau[-2:] = [80.0, 150.0]
    lags = np.array([40, 40, 40, 40, 40, 40, 64, 100], float)
    fit, left_out = aging.power_law_within_lags(tw, tau, 0.05 * tau, lags)
    assert left_out == [64, 100]
    assert fit.n == 6 and fit["beta"] == pytest.approx(0.5, abs=1e-9)
    assert fits.fit_power_law(tw, tau, 0.05 * tau)["beta"] > 0.6
    # nothing beyond the lags: the same fit as over every t_w
    same, none = aging.power_law_within_lags(tw[:6], tau[:6], 0.05 * tau[:6], lags[:6])
    assert none == [] and same["beta"] == pytest.approx(0.5, abs=1e-9)
    # fewer than MIN_TW left: no fit, and still the list
    assert aging.power_law_within_lags(tw, tau, 0.05 * tau, np.ones(8)) == (
        None, [int(t) for t in tw])


def test_a_probe_pooled_over_packs_sees_the_union_of_their_beads(tmp_path):
    a = analyse_aging(_aging_member(tmp_path / "a", n_pre=5, c=(8e-9) ** 2, seed=2))
    b = analyse_aging(_aging_member(tmp_path / "b", n_pre=5, c=(16e-9) ** 2, seed=3))
    # a pack pooled with itself: the same X and g at every pair, the sampling error / sqrt 2
    twice = aging.pool([a, a])
    np.testing.assert_allclose(twice.X, a.X, rtol=1e-12)
    np.testing.assert_allclose(twice.g, a.g, rtol=1e-12)
    np.testing.assert_allclose(twice.g_err, a.g_err / np.sqrt(2), rtol=1e-4)
    assert np.array_equal(twice.n_particles, 2 * a.n_particles)
    # two packs: X is the bead-weighted mean of theirs (X = k0^2 <dr^2> is a mean over beads)
    both = aging.pool([a, b])
    assert np.array_equal(both.tw, a.tw) and np.array_equal(both.lag, a.lag)
    w = a.n_particles / (a.n_particles + b.n_particles)
    np.testing.assert_allclose(both.X, w * a.X + (1 - w) * b.X, rtol=1e-12)
    # the more mobile pack (4x the mean-square displacement) decorrelates first: the pooled
    # probe's tau lies between the two packs'
    for tw in (1, 2, 4):
        lo, hi = b.per_tw[tw]["tau"], a.per_tw[tw]["tau"]
        assert lo < both.per_tw[tw]["tau"] < hi
    with pytest.raises(InputError, match=">= 2"):
        aging.pool([a])


def test_a_replica_sets_pooled_probe_is_the_pool_of_its_passing_packs(tmp_path):
    from taplab.analysis.pipeline.fit import aging_block
    from taplab.analysis.pipeline.pack_set import pooled_probe

    dirs = [_aging_member(tmp_path / f"replica={k}", n_pre=5, c=(8e-9 * k) ** 2, seed=k)
            for k in (1, 2)]
    results = [analyse_aging(d) for d in dirs]
    block = pooled_probe([d.name for d in dirs], results)
    want = aging_block(aging.pool(results))
    assert block["replicas"] == ["replica=1", "replica=2"]
    assert block["beta"]["value"] == pytest.approx(want["beta"]["value"], rel=1e-12)
    assert block["beta_by_decade"] == want["beta_by_decade"]
    assert block["n_particles"] > max(analyse_aging(d).n_particles.max() for d in dirs)
    one = pooled_probe(["replica=1"], results[:1])
    assert "beta" not in one and "fewer than two" in one["message"]
    # a set pools the analyses its packs' fits made: the same as analysing them again
    from taplab.analysis.pipeline.fit import FitOptions, fit_and_analyse

    fit, res = fit_and_analyse(dirs[0], FitOptions(figures=False))
    np.testing.assert_array_equal(res.X, results[0].X)
    assert fit["beta"]["value"] == aging_block(results[0])["beta"]["value"]


def test_taplab_fit_says_which_tau_it_left_out_of_beta_within_lags():
    from taplab.analysis.pipeline.fit import describe

    out = {"run": "r", "alpha": {"value": 1.2}, "beta": {"value": 0.8}, "messages": [],
           "beta_within_lags": {"value": 0.55, "ci95": [0.4, 0.7], "n": 6,
                                "t_w_left_out": [64, 100]}}
    lines = describe(out)
    assert lines[-1] == ("  note: 2 tau beyond their longest lag (t_w = 64, 100); without them "
                         "beta = 0.55 [0.4, 0.7]")
    out["beta_within_lags"]["t_w_left_out"] = []
    assert not any("longest lag" in line for line in describe(out))
