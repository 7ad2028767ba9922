"""A stage's own time step and cycles per tap: the knobs a paired probe changes.

A probe at another dt or another tap length must start from the very pack the base probe
started from, so these knobs live on the stage and leave every earlier stage's key alone.
"""

from __future__ import annotations

import pytest
from taplab.workflow import deck, protocol
from taplab.workflow.errors import InputError

DOC = {"stages": [{"kind": "prepare"}, {"kind": "compact", "amplitude_m": 300e-9, "taps": 2},
                  {"kind": "null", "taps": 1}, {"kind": "gentle", "taps": 3}]}


def _doc(**gentle) -> dict:
    stages = [dict(s) for s in DOC["stages"]]
    stages[3].update(gentle)
    return {"stages": stages}


def test_the_knobs_at_their_default_leave_every_key_as_before():
    """Keys added later stay out of the hash at their default: runs keyed before keep it."""
    base = protocol.from_dict(_doc())
    assert "dt_fraction" not in protocol.inputs_only(base.stages[3])
    assert "cycles" not in protocol.inputs_only(base.stages[3])
    # aging-window with 150 gentle taps, as hashed by the code before the knobs existed
    # (the replicas.json of a set started then)
    doc = protocol.load_document("aging-window")[0]
    protocol.set_path(doc, "stages[5].taps", 150)
    assert protocol.from_dict(doc).run_hash() == "4a62a57493fa558a"
    knob = protocol.from_dict(_doc(dt_fraction=0.3))
    assert knob.run_hash() != base.run_hash()
    assert [knob.stage_hash(i) == base.stage_hash(i) for i in range(4)] == [
        True, True, True, False]


def test_a_stage_runs_at_its_own_step_and_cycles():
    base = protocol.from_dict(_doc())
    knob = protocol.from_dict(_doc(dt_fraction=0.3, cycles=8))
    dt0, n0 = protocol.stage_timestep(base, 3)
    dt1, n1 = protocol.stage_timestep(knob, 3)
    rayleigh = base.scene.beads.rayleigh_time_s()
    assert dt0 <= 0.15 * rayleigh < dt0 * (1 + 1 / n0)
    assert dt1 <= 0.3 * rayleigh < dt1 * (1 + 1 / n1)
    assert protocol.stage_timestep(knob, 2) == (dt0, n0)  # the stage before keeps the scene's
    assert protocol.stage_scene(knob, 3).vibration.cycles == 8
    text = deck.render_taps(knob, 3, 4, 6, "r", [], [], 1)
    assert f"timestep        {dt1:.15g}" in text
    assert f"run {n1} post no" in text
    params = knob.as_dict()["stages"][3]
    assert (params["timestep_s"], params["cycles_used"], params["dt_fraction_used"]) == (
        dt1, 8, 0.3)


@pytest.mark.parametrize(("gentle", "field", "allowed"), [
    ({"dt_fraction": 0.6}, "stages[3].dt_fraction", "force_dt"),
    ({"dt_fraction": -0.1}, "stages[3].dt_fraction", "> 0"),
    ({"force_dt": True}, "stages[3].force_dt", "own dt_fraction"),
    ({"cycles": 1}, "stages[3].cycles", "ramp_cycles"),
])
def test_bad_stage_knobs_name_field_and_range(gentle, field, allowed):
    with pytest.raises(InputError) as err:
        protocol.from_dict(_doc(**gentle), "p.toml")
    assert err.value.field == field
    assert allowed in str(err.value)


def test_an_unstable_stage_step_is_accepted_when_forced():
    proto = protocol.from_dict(_doc(dt_fraction=0.6, force_dt=True))
    assert protocol.stage_scene(proto, 3).numerics.dt_fraction == 0.6


def test_a_path_with_a_slice_sets_every_stage_of_it():
    doc = _doc()
    protocol.set_path(doc, "stages[2:].dt_fraction", 0.3)
    assert [s.get("dt_fraction") for s in doc["stages"]] == [None, None, 0.3, 0.3]
    protocol.set_path(doc, "stages[1:3].cycles", 8)
    assert [s.get("cycles") for s in doc["stages"]] == [None, 8, 8, None]
    for bad in ("stages[9].taps", "stages[9:].taps", "stages[a].taps", "stages[1"):
        with pytest.raises(InputError) as err:
            protocol.set_path(_doc(), bad, 1, "c.toml", where="cells[0].set")
        assert err.value.field == f"cells[0].set.{bad}"
