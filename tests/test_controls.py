"""The controls of fit.json, on tap records built here (the real runs' quiet flags are
checked against the deck's own relaxation in tests/test_run_tiny.py)."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from taplab.analysis.controls import (
    MAX_GENTLE_DPHI,
    MAX_NOT_QUIET,
    MAX_NULL_RATIO,
    MAX_UNLOADED_ABOVE,
    overburden_block,
    pack_controls,
    rest_block,
)
from taplab.analysis.lid_layer import NO_OVERBURDEN, LoadedLayer
from taplab.analysis.pipeline.pack_set import passing
from taplab.analysis.pipeline.readers import loaded_layer
from taplab.workflow import store
from taplab.workflow.rundata import RunData

#: The overburden control's answer for a run without one: nothing to check, a pass.
FREE = (None, NO_OVERBURDEN)


def _taps(null_quiet: list[bool], probe_quiet: list[bool]) -> list[dict]:
    kinds = [("null", q) for q in null_quiet] + [("gentle", q) for q in probe_quiet]
    return [{"index": i + 1, "stage": k, "quiet": q} for i, (k, q) in enumerate(kinds)]


def test_a_pack_at_rest_passes_and_a_restless_one_is_named():
    n = 100
    limit = int(MAX_NOT_QUIET * n)
    block, messages = rest_block(_taps([False, True], [False] * limit + [True] * (n - limit)),
                                 "gentle")
    assert block["at_rest"] is True and messages == []
    assert block["probe_taps"] == n and block["probe_taps_not_quiet"] == limit
    assert block["null_taps_not_quiet"] == 1 and block["control_quiet"] is True

    block, messages = rest_block(_taps([True], [False] * (limit + 1) + [True] * (n - limit - 1)),
                                 "gentle")
    assert block["at_rest"] is False and len(messages) == 1
    assert f"{limit + 1} of its {n} gentle taps" in messages[0]


def test_a_control_tap_ended_by_the_cap_fails_and_old_records_say_unknown():
    block, messages = rest_block(_taps([True, False], [True] * 10), "gentle")
    assert block["at_rest"] is False and block["control_quiet"] is False
    assert len(messages) == 1 and "null-tap control" in messages[0]
    old = [{k: v for k, v in t.items() if k != "quiet"} for t in _taps([True], [True] * 3)]
    block, messages = rest_block(old, "gentle")
    assert block["at_rest"] is None and messages == []
    assert rest_block([], "gentle")[0]["at_rest"] is None


def _record(index: int, stage: str, F: float | None, phi: float | None, quiet: bool = True
            ) -> dict:
    return {"index": index, "stage": stage, "sliding_fraction": F, "phi_com": phi,
            "quiet": quiet}


def _pack(F_null: float, F_probe: float, dphi: float, quiet: bool = True) -> list[dict]:
    taps = [_record(1, "compact", 0.9, 0.570), _record(2, "null", F_null, 0.580)]
    n = 20
    taps += [_record(3 + i, "gentle", F_probe, 0.580 + dphi * (i + 1) / n, quiet)
             for i in range(n)]
    return taps


def test_a_pack_passes_every_control_only_inside_each_bound():
    # just inside each bound passes; beyond one fails that control alone
    ok = _pack(F_null=0.99 * MAX_NULL_RATIO * 0.3, F_probe=0.3, dphi=0.99 * MAX_GENTLE_DPHI)
    rest, controls, messages = pack_controls(ok, "gentle", layer=FREE)
    assert controls["passed"] is True and messages == []
    assert controls["gentle"]["dphi_com"] == pytest.approx(0.99 * MAX_GENTLE_DPHI, abs=1e-15)
    assert controls["null"]["ratio"] == pytest.approx(0.99 * MAX_NULL_RATIO)

    noisy = _pack(F_null=0.2 * 0.3, F_probe=0.3, dphi=0.0)
    _, controls, messages = pack_controls(noisy, "gentle", layer=FREE)
    assert controls["null"]["passed"] is False and controls["gentle"]["passed"] is True
    assert controls["passed"] is False and "null-tap control failed" in messages[0]

    compacting = _pack(F_null=0.0, F_probe=0.3, dphi=-2 * MAX_GENTLE_DPHI)
    _, controls, messages = pack_controls(compacting, "gentle", layer=FREE)
    assert controls["gentle"]["passed"] is False and controls["passed"] is False
    assert controls["gentle"]["dphi_com"] == pytest.approx(-2 * MAX_GENTLE_DPHI, abs=1e-15)
    assert "not gentle" in messages[0]

    creeping = _pack(F_null=0.0, F_probe=0.3, dphi=0.0, quiet=False)
    rest, controls, _ = pack_controls(creeping, "gentle", layer=FREE)
    assert rest["at_rest"] is False and controls["passed"] is False


def test_an_unanalysed_pack_is_unchecked_not_passed_and_a_failure_still_fails():
    taps = _pack(F_null=0.0, F_probe=0.3, dphi=0.0)
    for t in taps:
        t["sliding_fraction"] = None
    _, controls, _ = pack_controls(taps, "gentle", layer=FREE)
    assert controls["null"]["passed"] is None and controls["passed"] is None
    taps[-1]["phi_com"] = 0.59  # compacts by 1e-2: a failure is a failure, read or not
    _, controls, _ = pack_controls(taps, "gentle")
    assert controls["passed"] is False


def test_a_set_means_over_its_passing_packs_apart_and_names_the_others():
    rows = [{"replica": k, "controls_passed": p, "F_avg": 0.3, "phi_s": 0.6, "alpha": a,
             "beta": b, "x": 0.5, "tau_at_tw": {"10": 2.0, "100": 20.0}}
            for k, p, a, b in [(1, True, 1.0, 1.0), (2, True, 1.2, 1.4), (3, False, 3.0, 0.1),
                               (4, None, 3.0, 0.1)]]
    out = passing(rows)
    assert out["replicas"] == [1, 2] and out["failed"] == [3] and out["unchecked"] == [4]
    assert out["beta_mean"] == pytest.approx(1.2) and out["beta_n"] == 2
    assert out["beta_sem"] == pytest.approx(0.2)  # std(ddof=1) = 0.283, over sqrt(2)
    assert out["tau_at_tw_n"]["10"] == 2


def test_a_probe_that_slid_nothing_leaves_the_null_control_unchecked():
    _, controls, _ = pack_controls(_pack(F_null=0.0, F_probe=0.0, dphi=0.0), "gentle",
                                   layer=FREE)
    assert controls["null"]["passed"] is None and controls["passed"] is None


def _layer(unloaded_above: int, n_loaded: int = 50) -> LoadedLayer:
    return LoadedLayer(reselected=False, chosen_at=0, source="dumped", n_loaded=n_loaded,
                       depth_median_d=0.8,
                       depth_max_d=1.5, unloaded_above=unloaded_above)


def test_an_overburden_that_sank_fails_and_one_not_read_is_unchecked():
    limit = int(MAX_UNLOADED_ABOVE * 50)
    block, messages = overburden_block(_layer(limit))
    assert block["passed"] is True and messages == []
    assert block["unloaded_above_fraction"] == pytest.approx(limit / 50)
    block, messages = overburden_block(_layer(limit + 1))
    assert block["passed"] is False and "sank into the pile" in messages[0]
    assert f"{limit + 1} unloaded beads" in messages[0]
    # the 120-tap packs of the reference window: 44 of 56 (docs/results.md)
    assert overburden_block(_layer(44, 56))[0]["passed"] is False
    block, messages = overburden_block(None, "no kept state after tap 5 to read ...")
    assert block["passed"] is None and messages == [] and "tap 5" in block["message"]
    assert overburden_block(*FREE)[0]["passed"] is True
    # a pack passing the rest, with its overburden not read, is unchecked, not passed
    ok = _pack(F_null=0.0, F_probe=0.3, dphi=0.0)
    assert pack_controls(ok, "gentle")[1]["passed"] is None
    _, controls, messages = pack_controls(ok, "gentle", layer=(_layer(40), ""))
    assert controls["overburden"]["passed"] is False and controls["passed"] is False


def _hand_run(root, reselect: bool | None, states: dict[int, np.ndarray],
              loaded: dict[int, np.ndarray] | None = None) -> None:
    """A run directory with only what the loaded layer is read from: a 1 m bead diameter,
    taps 1-2 strong, 3-4 gentle, and the kept states given (z of beads 1..n; with
    ``loaded``, the dumped group of those states)."""
    cell = {} if reselect is None else {"lid_reselect": reselect}
    params = {"scene": {"lid_pressure_pa": 94.0, "beads": {"diameter_m": 1.0}},
              "inputs": {"scene": {"cell": {**cell, "lid_layer_diameters": 1.5}}}}
    root.mkdir()
    store.write_json_atomic(root / "params.json", params)
    with h5py.File(root / "run.h5", "w") as h5:
        store.put(h5.create_group("taps"), "index", [1, 2, 3, 4], "1")
        store.put(h5["taps"], "stage", ["compact", "compact", "gentle", "gentle"], "1")
        for tap, z in states.items():
            p = h5.create_group(f"states/{tap:06d}/particles")
            store.put(p, "id", np.arange(1, z.size + 1), "1")
            store.put(p, "position", np.column_stack([np.zeros_like(z)] * 2 + [z]), "m")
            if loaded and tap in loaded:
                store.put(p, "loaded", loaded[tap].astype(np.int8), "1")


def test_a_dumped_group_is_read_as_it_is_and_a_strong_probe_by_the_rule(tmp_path):
    # the state before the probe names its loaded beads: beads 1, 2 and 10 (not the rule's
    # top four), so the layer is theirs, whatever the positions say
    column = np.arange(10) * 0.5
    group = np.isin(np.arange(1, 11), [1, 2, 10])
    _hand_run(tmp_path / "dumped", True, {1: column, 2: column}, loaded={2: group})
    with RunData(tmp_path / "dumped") as data:
        layer, why = loaded_layer(data, "gentle")
        assert why == "" and layer.source == "dumped" and sorted(layer.ids) == [1, 2, 10]
        # median loaded z = 0.5 (bead 2): beads 3-9 lie above it, unloaded
        assert layer.unloaded_above == 7 and sorted(layer.above_ids) == list(range(3, 10))
        assert layer.depth_max_d == pytest.approx(4.5)
    # a strong probe re-selects at its own first tap: the group dumped before it is the old
    # one; the group that tap loaded is the one dumped after it, seen in the state before
    top = np.isin(np.arange(1, 11), [8, 9, 10])
    _hand_run(tmp_path / "strong", True, {0: column, 1: column}, loaded={0: group, 1: top})
    with RunData(tmp_path / "strong") as data:
        layer, why = loaded_layer(data, "compact")
    assert why == "" and layer.source == "dumped" and layer.chosen_at == 0
    assert sorted(layer.ids) == [8, 9, 10] and layer.unloaded_above == 0
    # without that state's column (recorded before it), the rule on the state before the tap
    _hand_run(tmp_path / "strong-old", True, {0: column, 1: column})
    with RunData(tmp_path / "strong-old") as data:
        layer, why = loaded_layer(data, "compact")
    assert why == "" and layer.source == "rule" and layer.chosen_at == 0
    assert sorted(layer.ids) == [7, 8, 9, 10] and layer.unloaded_above == 0
    # a dumped group with no bead in it: no overburden to read, said so
    _hand_run(tmp_path / "empty", True, {2: column}, loaded={2: np.zeros(10, bool)})
    with RunData(tmp_path / "empty") as data:
        layer, why = loaded_layer(data, "gentle")
    assert layer is None and "no bead carries the overburden" in why


def test_the_loaded_layer_is_read_back_by_the_decks_rule(tmp_path):
    # ten beads one above the other, 0.5 d apart: the top layer (1.5 d) holds the top four
    column = np.arange(10) * 0.5
    sunk = column.copy()
    sunk[6:] = column[6:] - 3.0  # the four loaded beads sink 3 d, below four unloaded ones
    _hand_run(tmp_path / "old", None, {0: column, 1: column, 2: sunk})
    with RunData(tmp_path / "old") as data:
        layer, why = loaded_layer(data, "gentle")
    assert why == "" and not layer.reselected and layer.chosen_at == 0
    assert layer.source == "rule"
    assert layer.n_loaded == 4 and sorted(layer.ids) == [7, 8, 9, 10]
    # sunk: the loaded beads at z 0, 0.5, 1, 1.5, the top at 2.5 (bead 6)
    assert layer.depth_median_d == pytest.approx(1.75) and layer.depth_max_d == 2.5
    assert layer.unloaded_above == 4  # beads 3-6, above z = 0.75
    assert overburden_block(layer)[0]["passed"] is False
    # re-selected before the last strong tap (tap 2): from the state after tap 1, where the
    # top is 2.5 and the layer z >= 1.0; after tap 2 beads 1 and 2 lie on top at 3 and 3.5
    lifted = sunk.copy()
    lifted[:2] = [3.0, 3.5]
    _hand_run(tmp_path / "new", True, {0: column, 1: sunk, 2: lifted})
    with RunData(tmp_path / "new") as data:
        layer, why = loaded_layer(data, "gentle")
    assert layer.reselected and layer.chosen_at == 1 and layer.source == "rule"
    assert sorted(layer.ids) == [3, 4, 5, 6, 9, 10]
    assert layer.unloaded_above == 2  # beads 1 and 2, above the loaded median 1.5
    assert layer.depth_median_d == pytest.approx(2.0) and layer.depth_max_d == 2.5
    # without the state it needs, unchecked
    _hand_run(tmp_path / "gap", True, {0: column, 2: sunk})
    with RunData(tmp_path / "gap") as data:
        layer, why = loaded_layer(data, "gentle")
    assert layer is None and "tap 1" in why
    # parameters that do not record the overburden: unchecked, not a free surface's pass
    store.write_json_atomic(tmp_path / "gap" / "params.json", {})
    with RunData(tmp_path / "gap") as data:
        layer, why = loaded_layer(data, "gentle")
    assert layer is None and overburden_block(layer, why)[0]["passed"] is None
