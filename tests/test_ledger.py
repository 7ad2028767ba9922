"""The ledger: records written atomically, never silently replaced, refused when malformed."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from taplab.workflow import campaign as cp
from taplab.workflow import ledger
from taplab.workflow.cli import main
from taplab.workflow.errors import DataError

DECKS = "ab" * 32


def _data(pack: int = 1, F: float = 0.3) -> dict:
    return {"campaign": "convergence", "cell": "base", "pack": pack, "seed": 15485863,
            "decks_sha256": DECKS, "n_particles": 238, "gentle_taps": 150,
            "controls_passed": True, "taps": [{"index": 1, "sliding_fraction": F}],
            "cost": {"particle_steps": 2e9, "speed": 1.5e6}, "fit": {}}


def _write(root: Path, data: dict, X: np.ndarray) -> ledger.Written:
    arrays = {"speckle/X": X}
    return ledger.write_record(
        root, data, lambda p: ledger.write_arrays_h5(
            p, [("speckle/X", X, "1", "k0^2 <dr^2>")], {"stage": "gentle"}), arrays)


def test_a_record_is_written_read_and_not_replaced(tmp_path):
    X = np.linspace(0.0, 1.0, 5)
    w = _write(tmp_path, _data(), X)
    assert w.status == "new"
    assert w.path.name == f"pack=1.{DECKS[:8]}.json"
    (rec,) = ledger.read_records(tmp_path, "convergence")
    assert (rec.cell, rec.pack, rec.decks, rec.controls_passed) == ("base", 1, DECKS, True)
    assert np.array_equal(rec.arrays()["speckle/X"], X)
    assert rec.arrays()["units"]["speckle/X"] == "1"
    # the same physics again: nothing written
    assert _write(tmp_path, _data(), X).status == "same"
    # other physics of the same pack on the same decks: filed beside, reported
    other = _write(tmp_path, _data(F=0.31), X)
    assert other.status == "differs" and other.other == w.path
    recs = ledger.read_records(tmp_path, "convergence")
    assert sorted(r.duplicate for r in recs) == [False, True]
    assert json.loads(w.path.read_text())["taps"][0]["sliding_fraction"] == 0.3
    # the second record again is the second record, not a third
    again = _write(tmp_path, _data(F=0.31), X)
    assert (again.status, again.path) == ("same", other.path)
    # the arrays are part of the physics: one bit of X differs
    X2 = X.copy()
    X2[-1] = np.nextafter(1.0, 2.0)
    assert _write(tmp_path, _data(), X2).status == "differs"
    # every record points at its own arrays
    recs = ledger.read_records(tmp_path, "convergence")
    assert len({r.arrays_path for r in recs}) == len(recs) == 3


def test_no_temporary_file_is_left_and_the_json_comes_last(tmp_path):
    def fail(path):
        raise RuntimeError("killed while writing the arrays")

    with pytest.raises(RuntimeError):
        ledger.write_record(tmp_path, _data(), fail, {})
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == []


@pytest.mark.parametrize(("edit", "says"), [
    (lambda d: d.pop("digest"), "without 'digest'"),
    (lambda d: d.update(pack="1"), "'pack' is '1'"),
    (lambda d: d.update(controls_passed="yes"), "'controls_passed'"),
    (lambda d: d.update(format=99), "newer than this"),
    (lambda d: d.update(pack=0), "packs count from 1"),
    (lambda d: d.update(cell="other"), "filed under"),
    (lambda d: d.update(taps=[1, 2]), r"taps\[0\] is 1"),
    (lambda d: d.update(fit={"beta": 1.0}), "fit.beta"),
])
def test_a_record_that_does_not_parse_is_named(tmp_path, edit, says, capsys):
    w = _write(tmp_path, _data(), np.zeros(3))
    d = json.loads(w.path.read_text())
    edit(d)
    w.path.write_text(json.dumps(d))
    with pytest.raises(DataError, match=says) as err:
        ledger.read_records(tmp_path, "convergence")
    assert w.path.name in str(err.value)
    assert main(["campaign", "status", "convergence", "--ledger", str(tmp_path),
                 "--runs", str(tmp_path / "runs")]) == 2
    assert w.path.name in capsys.readouterr().err


def test_truncated_json_and_swapped_arrays_are_refused(tmp_path):
    w = _write(tmp_path, _data(), np.zeros(3))
    text = w.path.read_text()
    w.path.write_text(text[: len(text) // 2])
    with pytest.raises(DataError, match="does not parse"):
        ledger.read_records(tmp_path, "convergence")
    w.path.write_text(text)
    (rec,) = ledger.read_records(tmp_path, "convergence")
    ledger.write_arrays_h5(rec.arrays_path, [("speckle/X", np.ones(3), "1", "")], {})
    with pytest.raises(DataError, match="SHA-256"):
        rec.arrays()


def test_the_decks_digest_keys_the_cell_not_the_seed_nor_comments():
    camp = cp.read("convergence")
    one = ledger.decks_digest(camp.protocol("base", 1))
    assert ledger.decks_digest(camp.protocol("base", 3)) == one
    assert ledger.decks_digest(camp.protocol("dt0.3", 1)) != one
    assert ledger.decks_digest(camp.protocol("base", 1), 2) != one  # the processors grid
