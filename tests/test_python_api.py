"""``import taplab``: the library's public face, on runs built without LIGGGHTS and on the
committed test ledger; and the examples of docs/python.md, run as they are written."""

from __future__ import annotations

import importlib
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
import synthetic_run as syn_run
import taplab
from taplab.analysis.pipeline.campaign_report import report_numbers
from taplab.analysis.trap.model import TrapModel
from taplab.workflow import ledger
from taplab.workflow.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "python.md"
DATA = ROOT / "tests" / "data"
CAMPAIGN = str(DATA / "campaign" / "tiny.toml")
LEDGER = DATA / "ledger"
HEAVY = ("h5py", "pandas", "scipy", "matplotlib", "pyvista", "numpy")


# ------------------------------------------------------------------------------ the package


def test_import_taplab_loads_nothing_heavy_and_every_public_name_resolves():
    code = ("import json, sys, taplab; print(json.dumps(sorted(m for m in sys.modules if "
            f"m.split('.')[0] in {HEAVY!r} or m.startswith('taplab.'))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, cwd="/")
    assert json.loads(out.stdout) == []
    assert Path(taplab.__file__).parent == ROOT / "api"
    assert set(taplab.__all__) <= set(dir(taplab))
    for name in taplab.__all__:
        assert getattr(taplab, name) is not None
    assert taplab.TrapModel is TrapModel
    assert taplab.InputError is InputError
    with pytest.raises(AttributeError, match=r"no attribute 'nope'"):
        _ = taplab.nope
    # the subpackages still resolve beside the public face
    for sub in ("taplab.workflow.cli", "taplab.analysis.pipeline.fit", "taplab.inputs"):
        assert importlib.import_module(sub).__name__ == sub


def test_opening_a_run_reads_nothing_heavy_before_a_table_or_a_state(tmp_path):
    syn_run.build(tmp_path / "run", syn_run.Spec(n_pre=3, n_gentle=4, kept_tw=(0, 1)))
    code = ("import sys, taplab; r = taplab.open(sys.argv[1]); r.status; r.params; "
            "print(sorted(m for m in ('pandas', 'scipy', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "run")],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


# ------------------------------------------------------------------------------ one run


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """The synthetic run (tests/synthetic_run.py), analysed and fitted through the API."""
    syn = syn_run.build(tmp_path_factory.mktemp("api") / "run")
    run = taplab.open(syn.root)
    assert isinstance(run, taplab.Run) and run.fit is None
    analysed = run.analyze(figures=False)
    fit = run.compute_fit(figures=False)
    return syn, run, analysed, fit


def test_the_taps_frame_is_summary_json_row_by_row(fitted):
    syn, run, _, _ = fitted
    rows = json.loads((syn.root / "summary.json").read_text())["taps"]
    taps = run.taps
    assert list(taps.index) == [r["index"] for r in rows] and taps.index.name == "tap"
    slips = sorted({k for r in rows for k in (r.get("sliding_fraction_by_slip_m") or {})},
                   key=float)
    assert slips == ["1e-10", "1e-09", "1e-08"]
    for r in rows:
        got = taps.loc[r["index"]]
        for key, value in r.items():
            if key == "sliding_fraction_by_slip_m":
                for s, v in value.items():
                    assert got[f"sliding_fraction_by_slip_m[{s}]"] == v
            elif value is None:
                assert np.isnan(got[key]), key
            else:
                assert got[key] == value, key
    assert "sliding_fraction_by_slip_m" not in taps.columns
    # every column has its unit, and the numbers are numbers (a null is NaN)
    units = taps.attrs["units"]
    assert set(units) == set(taps.columns) and None not in units.values()
    assert units["amplitude_m"] == "m" and units["sliding_fraction_by_slip_m[1e-09]"] == "1"
    assert taps["sliding_fraction"].dtype == float and taps["phi_surface"].dtype == float
    assert taps.loc[1, "phi_surface"] != taps.loc[1, "phi_surface"]  # null in the file: NaN
    measured = taps["sliding_fraction"].dropna()
    assert len(measured) == 11 and measured.between(0, 1).all()


def test_a_state_is_the_arrays_run_h5_holds(fitted):
    syn, run, _, _ = fitted
    assert run.kept_taps == syn.spec.kept_taps()
    assert run.probing_stage == "gentle"
    tap = run.kept_taps[5]
    state = run.state(tap)
    with h5py.File(syn.root / "run.h5") as h5:
        g = h5[f"states/{tap:06d}"]
        for name in ("id", "position", "radius"):
            np.testing.assert_array_equal(state.particles[name], g["particles"][name][()])
        for name in g["pairs"]:
            np.testing.assert_array_equal(state.pairs[name], g["pairs"][name][()])
    assert state.tap == tap and state.stage == "gentle" and state.attrs["tap"] == tap
    assert state.position.shape == (state.n_particles, 3) and state.radius.shape == (
        state.n_particles,)
    assert state.id is state.particles["id"] and state.velocity is None
    assert state.loaded is None and state.walls == {} and state.box is None
    assert state.n_contacts == len(state.pairs["id_i"]) > 0
    assert [s.tap for s in run.states()] == run.kept_taps


def test_the_fit_is_fit_json_and_analyze_returns_the_headline(fitted):
    syn, run, analysed, fit = fitted
    on_disk = json.loads((syn.root / "fit.json").read_text())
    assert run.fit == on_disk and fit == on_disk
    assert run.fit["beta"]["value"] == pytest.approx(syn.spec.beta, rel=1e-3)
    assert analysed["n_states"] == len(syn.spec.kept_taps())
    assert taplab.open(syn.root).fit == on_disk  # a fresh Run reads the same


def test_bad_input_names_the_argument_the_value_and_what_is_allowed(fitted, tmp_path):
    _, run, _, _ = fitted
    with pytest.raises(InputError, match=r"path = '.*nowhere' .*an existing directory"):
        taplab.open(tmp_path / "nowhere")
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"a run directory .* a replica set .* a sweep"):
        taplab.open(tmp_path / "empty")
    with pytest.raises(InputError, match=r"path = 42"):
        taplab.open(42)
    with pytest.raises(InputError, match=r"path = '.*empty' .*a run directory \(holding "
                                         r"params.json or run.h5\)"):
        taplab.Run(tmp_path / "empty")
    with pytest.raises(InputError, match=r"path = .* a replica set .* or a sweep"):
        taplab.RunSet(run.path)
    with pytest.raises(InputError, match=r"tap = 7 .*a tap with a kept state: 30, 31, .*"
                                          r"70 \(17 in all\)"):
        run.state(7)
    with pytest.raises(InputError, match=r"tap = '30'"):
        run.state("30")
    with pytest.raises(InputError, match=r"colour = 'red' .*AnalyzeOptions.*depth_bins"):
        run.analyze(colour="red")
    with pytest.raises(InputError, match=r"figure = False .*FitOptions.*figures"):
        run.compute_fit(figure=False)
    with pytest.raises(InputError, match=r"depth_bins|--depth-bins"):
        run.analyze(depth_bins=1)


def test_running_refuses_bad_arguments_before_any_liggghts(monkeypatch):
    from taplab import launch

    def no_run(*args, **kwargs):  # none of these may reach the runner
        raise AssertionError("run_file called")

    monkeypatch.setattr(launch, "run_file", no_run)
    cases = [(dict(protocol="no-such"), r"protocol = 'no-such' .*shipped"),
             (dict(protocol=3), "protocol = 3"),
             (dict(protocol="tiny", np=0), "np = 0 .*>= 1"),
             (dict(protocol="tiny", np=True), "np = True"),
             (dict(protocol="tiny", replicas=0), "replicas = 0"),
             (dict(protocol="tiny", jobs=0), "jobs = 0"),
             (dict(protocol="tiny", replicas=2, replica=3), r"replica = 3 .*\[1, 2\]"),
             (dict(protocol="tiny", member="taps=5"), "member = 'taps=5' .*it has no sweep"),
             (dict(protocol="tiny", np=10_000), "np = 10000 .*the cores"),
             (dict(protocol="tiny", out=1.5), "out = 1.5")]
    for kwargs, message in cases:
        with pytest.raises(InputError, match=message):
            taplab.run(**kwargs)


# ------------------------------------------------------------------------------ sets


@pytest.fixture(scope="module")
def replica_set(fitted, tmp_path_factory):
    """A replica set of two synthetic packs (the fitted run and one of another seed)."""
    syn, _, _, _ = fitted
    root = tmp_path_factory.mktemp("set") / "set"
    root.mkdir()
    shutil.copytree(syn.root, root / "replica=1")
    syn_run.build(root / "replica=2", syn_run.Spec(seed=8))
    (root / "replicas.json").write_text(json.dumps({
        "replicas": 2, "protocol": "synthetic", "base_seed": 7,
        "members": [{"replica": 1, "seed": 7, "dir": "replica=1"},
                    {"replica": 2, "seed": 8, "dir": "replica=2"}]}))
    return root


def test_a_replica_set_opens_with_its_packs_and_tables_its_fit(replica_set):
    packs = taplab.open(replica_set)
    assert isinstance(packs, taplab.RunSet) and packs.kind == "replicas"
    assert list(packs.members) == ["replica=1", "replica=2"]
    assert all(isinstance(m, taplab.Run) for m in packs.members.values())
    assert packs.manifest["replicas"] == 2 and packs.fit is None
    with pytest.raises(InputError, match=r"RunSet.table = .*compute_fit"):
        packs.table()
    packs.analyze(figures=False)
    out = packs.compute_fit(figures=False)
    assert packs.fit == json.loads((replica_set / "fit.json").read_text()) == out
    table = packs.table()
    assert list(table["replica"]) == [1, 2] and list(table["seed"]) == [7, 8]
    for (_, row), run in zip(table.iterrows(), packs.runs(), strict=True):
        assert row["alpha"] == run.fit["alpha"]["value"]
        assert row["beta"] == run.fit["beta"]["value"]
        F = run.taps["sliding_fraction"].dropna()
        assert row["F_avg"] == pytest.approx(F.mean(), rel=1e-12)
    assert {"tau_at_tw[10]", "tau_at_tw[100]", "controls_passed"} <= set(table.columns)


def test_a_sweep_opens_by_value_and_its_members_may_be_sets(fitted, replica_set, tmp_path):
    syn, _, _, _ = fitted
    sweep = tmp_path / "sweep"
    for label in ("taps=40", "taps=5"):
        shutil.copytree(syn.root, sweep / label)
    s = taplab.open(sweep)
    assert s.kind == "sweep" and list(s.members) == ["taps=5", "taps=40"]
    assert [r.label for r in s.runs()] == ["taps=5", "taps=40"] and s.manifest is None
    nested = tmp_path / "nested"
    for label in ("k=2", "k=10"):
        shutil.copytree(replica_set, nested / label)
    s = taplab.open(nested)
    assert s.kind == "sweep" and list(s.members) == ["k=2", "k=10"]
    assert all(isinstance(m, taplab.RunSet) and m.kind == "replicas"
               for m in s.members.values())
    assert [r.path.relative_to(nested).as_posix() for r in s.runs()] == [
        "k=2/replica=1", "k=2/replica=2", "k=10/replica=1", "k=10/replica=2"]
    # a sweep's fit.json rows, as fit_sweep writes them, make its table
    (nested / "fit.json").write_text(json.dumps({"members": [
        {"label": "k=2", "alpha": 0.8, "alpha_ci95": [0.7, 0.9], "tau_at_tw": {"10": 3.0},
         "tau_curve": {"t_w": [1, 2], "tau": [3, 4]}}]}))
    table = s.table()
    assert table.loc[0, "alpha_ci95[lo]"] == 0.7 and table.loc[0, "alpha_ci95[hi]"] == 0.9
    assert table.loc[0, "tau_at_tw[10]"] == 3.0
    assert table.loc[0, "tau_curve"] == {"t_w": [1, 2], "tau": [3, 4]}


# ------------------------------------------------------------------------------ campaigns


def test_a_campaign_tables_its_records_as_the_ledger_holds_them():
    camp = taplab.open_campaign(CAMPAIGN, ledger=LEDGER)
    assert camp.name == "tiny" and camp.cells == ["base", "dt0.3"]
    records = camp.records
    recs = ledger.read_records(LEDGER, "tiny")
    assert len(records) == len(recs) == 4 and records["pooled"].all()
    for (_, row), rec in zip(records.iterrows(), recs, strict=True):
        d = rec.data
        assert (row["cell"], row["pack"], row["seed"]) == (d["cell"], d["pack"], d["seed"])
        assert row["controls_passed"] == d["controls_passed"]
        for key in ("alpha", "beta"):
            want = d["fit"][key]["value"]
            assert row[key] == want if want is not None else np.isnan(row[key]), key
        assert row["particle_steps"] == d["cost"]["particle_steps"]
        gentle = [t["sliding_fraction"] for t in d["taps"] if t["stage"] == "gentle"
                  and t["sliding_fraction"] is not None]
        assert row["F_avg"] == pytest.approx(np.mean(gentle), rel=1e-12)
        assert camp.fit(d["cell"], d["pack"]) == d["fit"]
        taps = camp.taps(d["cell"], d["pack"])
        assert list(taps.index) == [t["index"] for t in d["taps"]]
    report = camp.report()
    full = report_numbers(CAMPAIGN, LEDGER)
    assert "_packs" in full and "_packs" not in report
    del full["_packs"]
    assert json.dumps(report, sort_keys=True) == json.dumps(full, sort_keys=True)  # NaN alike
    assert [c["name"] for c in report["cells"]] == ["base", "dt0.3"]


def test_a_campaign_refuses_what_it_does_not_hold(tmp_path):
    camp = taplab.open_campaign(CAMPAIGN, ledger=LEDGER)
    with pytest.raises(InputError, match=r"cell = 'nope' .*base, dt0.3"):
        camp.fit("nope", 1)
    with pytest.raises(InputError, match=r"pack = 3 .*with a record: 1, 2"):
        camp.taps("base", 3)
    with pytest.raises(InputError, match=r"ledger = .*missing.* an existing ledger"):
        taplab.open_campaign(CAMPAIGN, ledger=tmp_path / "missing")
    with pytest.raises(InputError, match=r"CAMPAIGN = 'no-such' .*shipped campaign"):
        taplab.open_campaign("no-such", ledger=LEDGER)
    with pytest.raises(InputError, match=r"np = 0"):
        taplab.open_campaign(CAMPAIGN, ledger=LEDGER, np=0)


# ------------------------------------------------------------------------------ trap model


def test_the_trap_model_in_one_call_is_the_models_own():
    out = taplab.solve_trap_model(0.05, [1, 10, 100], clock="taps", tau=True)
    sol = TrapModel(0.05).solve([1, 10, 100], clock="taps")
    assert out["F"] == sol.F.tolist() and out["x"] == 0.05
    assert out["tau"] == pytest.approx(sol.tau([1, 10, 100]).tolist())
    assert out["regime"] == "aging (x <= 1)" and isinstance(out["F_first_tap_exact"], float)
    assert taplab.solve_trap_model(2.0, 10)["regime"] == "stationary (x > 1)"
    with pytest.raises(InputError, match=r"dsigma = -1"):
        taplab.solve_trap_model(-1, [1])
    with pytest.raises(InputError, match=r"level = 1.5"):
        taplab.solve_trap_model(0.05, [1], level=1.5)
    with pytest.raises(InputError, match=r"clock = 'days'"):
        taplab.solve_trap_model(0.05, [1], clock="days")


# ------------------------------------------------------------------------------ the docs


def _python_blocks(text: str) -> list[tuple[int, str]]:
    """(line of the block's first line, code) of every ```python block."""
    return [(text[: m.start(1)].count("\n") + 1, m.group(1))
            for m in re.finditer(r"^```python\n(.*?)^```", text, re.M | re.S)]


def test_the_docs_list_every_column_of_the_tap_table_with_its_unit():
    text = DOC.read_text()
    rows = dict(re.findall(r"^\| `([\w\[\]]+)` \| ([^|]+?) \|", text, re.M))
    documented = {k: ("" if u == "—" else u) for k, u in rows.items() if k in taplab.TAP_UNITS
                  or k.endswith("]")}
    assert documented == {k: u for k, (u, _) in taplab.TAP_UNITS.items()}
    assert "[docs/python.md](docs/python.md)" in (ROOT / "README.md").read_text()
    assert len(_python_blocks(text)) >= 8


@pytest.mark.liggghts
def test_the_examples_of_docs_python_md_run_as_written(tmp_path, monkeypatch, liggghts_bin):
    """Every ```python block of docs/python.md, in order, in one namespace, from a scratch
    directory (with the repository's tests/data beside it, as from the repository's root)."""
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "data").symlink_to(DATA)
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "docs_python_md"}
    for line, code in _python_blocks(DOC.read_text()):
        exec(compile("\n" * (line - 1) + code, str(DOC), "exec"), ns)
    run, taps, state = ns["run"], ns["taps"], ns["state"]
    assert run.status == "complete" and run.fit is None
    assert set(taps.columns) <= {*taplab.TAP_UNITS, *(c for c in taps.columns
                                                       if c.startswith("sliding_fraction_by"))}
    assert taps["sliding_fraction"].notna().sum() >= 3
    assert state.position.shape == (state.n_particles, 3) and state.n_contacts > 0
    assert len(ns["table"]) == 1 and ns["packs"].kind == "replicas"
    assert len(ns["records"]) == 4


def test_python_m_taplab_is_the_command_and_keeps_its_exit_codes():
    """Where the venv's scripts are not on PATH (a notebook's kernel), ``python -m taplab``."""
    ok = subprocess.run([sys.executable, "-m", "taplab", "--version"], capture_output=True,
                        text=True, check=False)
    assert ok.returncode == 0 and "taplab" in ok.stdout + ok.stderr
    bad = subprocess.run([sys.executable, "-m", "taplab", "campaign", "status", "no-such"],
                         capture_output=True, text=True, check=False)
    assert bad.returncode == 2 and "no-such" in bad.stderr
    assert "Traceback" not in bad.stderr
