"""``taplab model`` on the command line."""

from __future__ import annotations

import json

import h5py
import pytest
from taplab.analysis.trap import forms as trap_forms
from taplab.workflow import cli


def test_json_output(capsys):
    code = cli.main(["model", "--dsigma", "0.05", "--times", "0,1,10,100", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 0
    assert out["clock"] == "continuous" and out["t"] == [0, 1, 10, 100]
    # F(0) is the exact first-tap value (solver accuracy ~1e-13, so 1e-10)
    assert out["F"][0] == pytest.approx(trap_forms.first_tap_yield(0.05), rel=1e-10)
    assert all(e < 1e-6 for e in out["error_estimate"]) and out["warnings"] == []


def test_taps_clock_with_tau(capsys, tmp_path):
    target = tmp_path / "model.json"
    code = cli.main(["model", "--dsigma", "0.05", "--clock", "taps", "--times", "0,1,10",
                     "--tau", "--json", "--out", str(target)])
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["clock"] == "taps" and len(out["tau"]) == 3
    assert json.loads(target.read_text())["F"] == out["F"]


def test_hdf5_output_carries_units(tmp_path, capsys):
    target = tmp_path / "model.h5"
    assert cli.main(["model", "--dsigma", "0.05", "--times", "1,10", "--tau",
                     "--h5", str(target)]) == 0
    with h5py.File(target) as h5:
        g = h5["trap_model"]
        assert g.attrs["clock"] == "continuous"
        assert all(g[k].attrs["units"] == "1" for k in ("t", "F", "error_estimate", "tau"))
        assert g["F"][0] == pytest.approx(0.1000847, rel=1e-6)


@pytest.mark.parametrize(("argv", "field"), [
    (["--dsigma", "-0.1"], "dsigma"),
    (["--dsigma", "0.05", "--sigma0", "0"], "sigma0"),
    (["--dsigma", "0.05", "--times", "10,1"], "times"),
    (["--dsigma", "0.05", "--times=-1,1"], "times"),
    (["--dsigma", "0.05", "--times", "1,x"], "--times"),
    (["--dsigma", "0.05", "--clock", "taps", "--times", "1.5"], "times"),
])
def test_bad_input_exits_2_naming_the_field(argv, field, capsys):
    assert cli.main(["model", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("taplab model: error: ") and field in err and "Traceback" not in err


def test_coarse_quadrature_warns_on_stderr(capsys):
    assert cli.main(["model", "--dsigma", "0.05", "--nodes", "2", "--times", "1,1e6",
                     "--json"]) == 0
    cap = capsys.readouterr()
    assert "warning" in cap.err and json.loads(cap.out)["warnings"]


def test_figures(tmp_path, capsys):
    assert cli.main(["model", "--dsigma", "0.05", "--times", "1", "--figure",
                     str(tmp_path)]) == 0
    for name in ("trap_fig4.png", "trap_exponents.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    expo = json.loads((tmp_path / "trap_exponents.json").read_text())
    # 1/F grows nearly linearly (exponent 1 - x = 0.95 up to log corrections)
    for clock in ("continuous", "taps"):
        assert expo[clock]["inv_F"]["exponent"] == pytest.approx(0.95, abs=0.02)
