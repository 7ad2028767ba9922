"""Decks are data: golden files, no absolute paths, whole periods, strict templates."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import jinja2
import pytest
from taplab.workflow import deck, protocol, render_all

GOLDEN = Path(__file__).parent / "data" / "golden"


def _golden_module():
    spec = importlib.util.spec_from_file_location("make_golden", GOLDEN / "make_golden.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_tiny_decks_match_the_golden_files():
    files = _golden_module().golden_files()
    stored = sorted(p.relative_to(GOLDEN / "tiny").as_posix()
                    for p in (GOLDEN / "tiny").rglob("*") if p.is_file())
    assert sorted(files) == stored
    for rel, text in files.items():
        assert text == (GOLDEN / "tiny" / rel).read_text(), (
            f"{rel} changed: if intended, run tests/data/golden/make_golden.py and read the diff")


def test_decks_hold_no_absolute_path_and_mpi_grid_only_for_several_ranks():
    proto = protocol.read("default")
    one = render_all.render(proto, 1)
    two = render_all.render(proto, 2)
    for name, text in one.items():
        if name.endswith(".in"):
            assert "/work" not in text and "/tmp" not in text and "/home" not in text
            assert "processors" not in text
    # z is never split by default: the upper half of the box holds no beads
    assert all("processors      * * 1" in t for n, t in two.items() if n.endswith(".in"))


def _gentle(proto) -> int:
    return next(i for i, st in enumerate(proto.stages) if st.kind == "gentle")


def test_tap_segment_runs_whole_periods_with_the_derived_step():
    proto = protocol.read("default")
    # the gentle stage runs at its own modulus (100 MPa), hence its own step
    gentle = _gentle(proto)
    dt, n = proto.scene.timestep(protocol.stage_modulus(proto, gentle))
    assert dt < proto.scene.timestep()[0]
    text = deck.render_taps(proto, gentle, 11, 20, "../x/end.restart", [15], [15])
    # the deck writes numbers with 15 significant digits
    assert re.search(rf"^timestep\s+{re.escape(f'{dt:.15g}')}$", text, re.M)
    assert f"run {n} post no" in text
    assert "variable tap loop 11 20" in text
    assert 'if "${tap} == 15" then "write_dump all custom' in text
    # contacts requested -> the computes exist; no dump command runs during the cycles
    assert "compute pgl all pair/gran/local pos id force" in text
    cycle = text.split("label cycle")[1].split("unfix vib")[0]
    assert "dump" not in cycle


def test_no_contact_compute_when_no_contact_state_is_kept():
    proto = protocol.read("default")
    text = deck.render_taps(proto, _gentle(proto), 11, 20, "../x/end.restart", [20], [])
    assert "pair/gran/local" not in text


def test_undefined_template_variables_are_errors():
    env = deck.environment()
    with pytest.raises(jinja2.UndefinedError):
        env.from_string("{{ no_such_value }}").render()
