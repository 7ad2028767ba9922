"""What a yield is: F <= 1, the absolute-slip fractions, the slip histogram, the null-tap control.

One small real run (~90 beads): a prepared pack, 2 null taps (the cell at rest for a tap's
duration), 3 gentle taps, analysed by ``taplab analyze``.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from taplab.analysis.pipeline.analyze import analyze_run
from taplab.analysis.yields import YieldEvents
from taplab.workflow import protocol
from taplab.workflow.rundata import RunData
from taplab.workflow.runner import Runner, RunOptions


def _events(slip_m, lost, created_after=0, n_after=None) -> YieldEvents:
    slip_m = np.asarray(slip_m, float)
    n = len(slip_m)
    lost = np.asarray(lost, bool)
    n_after = n_after if n_after is not None else n - int(lost.sum()) + created_after
    created = np.zeros(n_after, bool)
    created[:created_after] = True
    return YieldEvents(n_before=n, n_after=n_after, n_pairs_before=n, n_pairs_after=n_after,
                       lost=lost, created=created, slid_before=np.zeros(n, bool),
                       slid=np.zeros(n_after, bool), slip=np.where(lost, np.nan, 0.0),
                       tolerance=1e-2, n_fit_iterations=1, slip_m=slip_m)


def test_absolute_slip_fractions_count_lost_contacts_at_every_threshold():
    # 10 old contacts: 2 lost, slips 0, 5e-11, 2e-10, 3e-9, 4e-9, 2e-8, 5e-8, 1e-12
    slip = [np.nan, np.nan, 0.0, 5e-11, 2e-10, 3e-9, 4e-9, 2e-8, 5e-8, 1e-12]
    ev = _events(slip, [True, True] + [False] * 8, created_after=3)
    by = ev.fraction_by_slip_m()
    assert by == {"1e-10": (2 + 5) / 10, "1e-09": (2 + 4) / 10, "1e-08": (2 + 2) / 10}
    assert ev.yield_fraction == 0.2  # lost only: none slid by the relative test
    assert ev.created_fraction == pytest.approx(3 / 11)


def test_no_slip_lengths_no_absolute_fractions():
    ev = _events([0.0, 0.0], [False, False])
    ev.slip_m = None
    assert ev.fraction_by_slip_m() == {}


DOC = {"scene": {"cell": {"window_x_diameters": 5.0, "window_y_diameters": 5.0,
                          "fill_height_diameters": 3.0},
                 "vibration": {"cycles": 2},
                 "relaxation": {"quiet_ratio": 1e-8, "max_s": 4e-3}},
       "stages": [{"kind": "prepare"},
                  {"kind": "null", "taps": 2, "keep_contacts": "all"},
                  {"kind": "gentle", "taps": 3, "keep_contacts": "all"}]}


@pytest.fixture(scope="module")
def analysed(tmp_path_factory) -> tuple:
    root = tmp_path_factory.mktemp("controls") / "run"
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("TAPLAB_CACHE", "off")
        Runner(protocol.from_dict(DOC), root, RunOptions(progress=False)).run()
    return root, analyze_run(root, figures=True)


@pytest.mark.liggghts
def test_yield_fractions_are_fractions_and_the_null_tap_is_quiet(analysed):
    """F <= 1 on every tap; the null taps' F is far below the gentle taps'.

    A null tap moves nothing: only what still relaxes after the preparation can slide
    (measured on this pack: F_null ~ 0.01 against ~0.3 for a 50 nm tap). The control passes
    when the null taps slide less than a fifth of what the gentle taps do.
    """
    root, out = analysed
    s = RunData(root).summary
    for t in s["taps"]:
        assert t["sliding_fraction"] is not None
        assert 0.0 <= t["sliding_fraction"] <= 1.0
        by = t["sliding_fraction_by_slip_m"]
        assert list(by) == ["1e-10", "1e-09", "1e-08"]
        assert by["1e-10"] >= by["1e-09"] >= by["1e-08"]
    ctl = s["contacts"]["controls"]
    assert ctl["null"]["n_taps"] == 2 and ctl["probe"]["n_taps"] == 3
    assert ctl["probe_amplitude_m"] == pytest.approx(50e-9)
    assert ctl["null"]["mean_F"] < 0.2 * ctl["probe"]["mean_F"], ctl
    assert (root / "figures" / "contacts_slip.png").is_file()
    assert out["controls"] == ctl


@pytest.mark.liggghts
def test_slip_histogram_gives_the_same_fractions_as_the_summary(analysed):
    """Two paths to one number: the stored histogram of slips against the per-tap fractions.

    1e-9 m and 1e-8 m are bin edges of the histogram (4 bins per decade from 1e-15 m), so the
    fraction above them follows from the counts exactly.
    """
    root, _ = analysed
    s = RunData(root).summary
    by_tap = {t["index"]: t for t in s["taps"]}
    with h5py.File(root / "run.h5") as h5:
        g = h5["analysis/slip_histogram"]
        edges, counts = g["edges"][()], g["counts"][()]
        taps, above, lost = g["tap"][()], g["above"][()], g["lost"][()]
        assert g["edges"].attrs["units"] == "m"
        col = h5["taps/sliding_fraction_by_slip_m"][()]
        assert list(h5["taps/sliding_fraction_by_slip_m"].attrs["thresholds_m"]) == [
            1e-10, 1e-9, 1e-8]
    for k, tap in enumerate(taps.tolist()):
        row = by_tap[tap]
        n = row["n_contacts_before"]
        for key, thr in (("1e-09", 1e-9), ("1e-08", 1e-8)):
            i = int(np.argmin(np.abs(np.log10(edges) - np.log10(thr))))
            frac = (counts[k, i:].sum() + above[k] + lost[k]) / n
            assert frac == pytest.approx(row["sliding_fraction_by_slip_m"][key], abs=1e-12)
        assert col[tap - 1, 1] == pytest.approx(row["sliding_fraction_by_slip_m"]["1e-09"])


@pytest.mark.liggghts
def test_no_yield_fraction_across_a_change_of_modulus(tmp_path, monkeypatch):
    """The first tap of a stage at another modulus compares two packs of different
    stiffness (the pack re-settled between them): it gets no yield fraction, and says why."""
    monkeypatch.setenv("TAPLAB_CACHE", "off")
    doc = {**DOC, "scene": {**DOC["scene"], "vibration": {"cycles": 1, "envelope": "hann"}},
           "stages": [{"kind": "prepare"},
                      {"kind": "null", "taps": 2, "keep_contacts": "all",
                       "youngs_modulus_pa": 1e8}]}
    Runner(protocol.from_dict(doc), tmp_path / "r", RunOptions(progress=False)).run()
    out = analyze_run(tmp_path / "r", figures=False)
    s = RunData(tmp_path / "r").summary
    assert s["taps"][0]["sliding_fraction"] is None
    assert s["taps"][1]["sliding_fraction"] is not None
    assert any("modulus changed" in n for n in out["notes"])
    with h5py.File(tmp_path / "r" / "run.h5") as h5:
        # the contact statistics of each state use its own stage's modulus
        assert h5["analysis"].attrs["youngs_modulus_pa"] == pytest.approx(1e7)
