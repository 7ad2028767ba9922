"""Protocol files: every shipped one loads; bad input names field, value and allowed range."""

from __future__ import annotations

import tomllib

import pytest
from taplab.workflow import protocol, schedule
from taplab.workflow.cli import main
from taplab.workflow.errors import ConfigError, InputError

BASE = {"stages": [{"kind": "prepare"}, {"kind": "gentle", "taps": 3}]}


def _with(path: str, value) -> dict:
    doc = {"scene": {}, "stages": [dict(s) for s in BASE["stages"]]}
    head, _, key = path.rpartition(".")
    node = doc
    for part in head.split("."):
        if part.startswith("stages["):
            node = node["stages"][int(part[7:-1])]
        else:
            node = node.setdefault(part, {})
    node[key] = value
    return doc


def test_every_shipped_protocol_loads():
    names = protocol.shipped()
    assert {"default", "tiny", "aging", "aging-window", "fig1-compaction",
            "fig3-aging", "fig3-window"} <= set(names)
    for name in names:
        for _, proto in protocol.read_variants(name):
            assert proto.stages[0].kind == "prepare"
    assert [lbl for lbl, _ in protocol.read_variants("fig1-compaction")] == [
        "taps=0", "taps=5", "taps=15", "taps=80"]
    # the sweep shares the preparation: one prepared pack serves the four runs
    keys = {p.stage_hash(0) for _, p in protocol.read_variants("fig1-compaction")}
    assert len(keys) == 1
    fig3 = protocol.read_variants("fig3-aging")
    assert [lbl for lbl, _ in fig3] == ["taps=0", "taps=20", "taps=120"]
    # Fig. 3's runs share one prepared pack, and it is the aging protocol's own
    assert {p.stage_hash(0) for _, p in fig3} == {protocol.read("aging").stage_hash(0)}


@pytest.mark.parametrize(("path", "value", "field", "allowed"), [
    ("stages[1].amplitude_m", -5e-8, "stages[1].amplitude_m", "[0"),
    ("scene.vibration.frequency_hz", 0.0, "scene.vibration.frequency_hz", "(0"),
    ("scene.cell.window_x_diameters", 3.0, "scene.cell.window_x_diameters", "[4"),
    ("scene.numerics.dt_fraction", 0.6, "scene.numerics.dt_fraction", "max_stable_fraction"),
    ("scene.beads.colour", "red", "scene.beads.colour", "known keys"),
    ("stages[1].kind", "shake", "stages[1].kind", "gentle"),
    ("scene.fluid.kind", "oil", "scene.fluid.kind", "'water'"),
    ("stages[1].taps", 2.5, "stages[1].taps", "integer"),
    ("stages[1].keep_particles", "log:x", "stages[1].keep_particles", "log:N"),
])
def test_bad_values_name_field_value_and_range(path, value, field, allowed):
    with pytest.raises(InputError) as err:
        protocol.from_dict(_with(path, value), "p.toml")
    assert err.value.field == field
    assert repr(value) in str(err.value)
    assert allowed in str(err.value)


def test_missing_stage_kind_and_missing_stages_are_refused():
    with pytest.raises(InputError, match=r"stages\[0\]\.kind"):
        protocol.from_dict({"stages": [{"seed": 100003}]})
    with pytest.raises(InputError, match="stages"):
        protocol.from_dict({"stages": []})


def test_unstable_step_is_accepted_only_when_forced():
    doc = _with("scene.numerics.dt_fraction", 0.6)
    doc["scene"]["numerics"]["force_dt"] = True
    assert protocol.from_dict(doc).scene.numerics.dt_fraction == 0.6


def test_hash_ignores_name_and_follows_inputs():
    a = protocol.from_dict({**BASE, "name": "a"})
    b = protocol.from_dict({**BASE, "name": "b"})
    c = protocol.from_dict(_with("stages[1].amplitude_m", 6e-8))
    assert a.run_hash() == b.run_hash() != c.run_hash()
    assert a.stage_hash(0) == c.stage_hash(0)  # same preparation: shareable


def test_schedules():
    assert schedule.parse("all", 3) == [1, 2, 3]
    assert schedule.parse("every:4", 10) == [4, 8, 10]
    assert schedule.parse("log:1", 100) == [1, 10, 100]
    assert schedule.parse("log:1+pairs", 100) == [1, 9, 10, 99, 100]
    assert schedule.parse("list:2,5", 5) == [2, 5]
    assert schedule.parse("none", 5) == []


def test_cli_bad_protocol_exits_2_without_traceback(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[[stages]]\nkind = "prepare"\n[[stages]]\nkind = "gentle"\n'
                   "amplitude_m = -1e-9\n")
    assert main(["deck", str(bad), "--out", str(tmp_path / "d")]) == 2
    err = capsys.readouterr().err
    assert "stages[1].amplitude_m" in err and "-1e-09" in err and "Traceback" not in err


def test_cli_invalid_toml_exits_2(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[[stages]\n")
    assert main(["deck", str(bad), "--out", str(tmp_path / "d")]) == 2
    assert "valid TOML" in capsys.readouterr().err


def test_cli_missing_liggghts_exits_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("TAPLAB_LIGGGHTS", "no-such-liggghts-binary")
    assert main(["run", "tiny", "--out", str(tmp_path / "r"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "LIGGGHTS not found" in err and "Traceback" not in err


def test_shipped_files_are_valid_toml():
    for path in protocol.shipped().values():
        tomllib.loads(path.read_text())


def test_amplitude_beyond_a_quarter_diameter_is_refused():
    with pytest.raises(InputError, match=r"stages\[1\]\.amplitude_m.*quarter bead diameter"):
        protocol.from_dict(_with("stages[1].amplitude_m", 1e-4))


def test_the_documented_key_table_is_the_generated_one():
    from pathlib import Path

    from taplab.workflow.keys import markdown

    text = (Path(__file__).parents[1] / "docs" / "protocols.md").read_text()
    table = text.split("<!-- keys:start (generated: taplab protocols --keys) -->\n")[1]
    assert table.split("\n<!-- keys:end -->")[0] == markdown(), (
        "docs/protocols.md's key table is stale: paste the output of 'taplab protocols --keys'")


@pytest.mark.liggghts
def test_a_stage_of_zero_taps_is_a_valid_no_op(tmp_path, monkeypatch):
    """fig1-compaction's first curve has 0 strong taps: the stage must pass through."""
    from taplab.workflow.runner import Runner, RunOptions

    monkeypatch.setenv("TAPLAB_CACHE", "off")
    doc = {"scene": {"cell": {"window_x_diameters": 4.0, "window_y_diameters": 4.0,
                              "fill_height_diameters": 3.0},
                     "vibration": {"cycles": 1, "envelope": "hann"},
                     "relaxation": {"max_s": 1e-3}},
           "stages": [{"kind": "prepare"}, {"kind": "compact", "taps": 0,
                                            "amplitude_m": 3e-7},
                      {"kind": "gentle", "taps": 1}]}
    s = Runner(protocol.from_dict(doc), tmp_path / "r", RunOptions(progress=False)).run()
    assert s["status"] == "complete"
    assert [t["stage"] for t in s["taps"]] == ["gentle"]


def test_until_quiet_belongs_to_a_rest_and_fits_inside_its_cap():
    with pytest.raises(InputError, match=r"stages\[1\]\.until_quiet.*only for kind = 'null'"):
        protocol.from_dict({"stages": [{"kind": "prepare"},
                                       {"kind": "gentle", "taps": 4, "until_quiet": 2}]})
    with pytest.raises(InputError, match=r"until_quiet.*<= taps = 3"):
        protocol.from_dict({"stages": [{"kind": "prepare"},
                                       {"kind": "null", "taps": 3, "until_quiet": 4}]})
    # a rest of 0 taps is a no-op like any stage of 0 taps (a sweep of the rest down to 0)
    protocol.from_dict({"stages": [{"kind": "prepare"},
                                   {"kind": "null", "taps": 0, "until_quiet": 3}]})
    rest = protocol.from_dict({"stages": [{"kind": "prepare"}, {
        "kind": "null", "taps": 40, "until_quiet": 3, "check_every": 3,
        "restart_every": 25}]}).stages[1]
    assert rest.stops_early and rest.segment_taps == 3


@pytest.mark.liggghts
def test_a_rest_until_quiet_stops_at_the_first_check_after_enough_quiet_taps(tmp_path,
                                                                           monkeypatch):
    """After a strong tap the rest runs null taps until two in a row ended quiet by the deck's
    own test (their final kinetic energy below the quiet threshold), then the next stage goes
    on from there; the stop is read from the taps' own energies, whatever they are."""
    from taplab.workflow.runner import Runner, RunOptions

    monkeypatch.setenv("TAPLAB_CACHE", "off")
    cap = 8
    doc = {"scene": {"cell": {"window_x_diameters": 4.0, "window_y_diameters": 4.0,
                              "fill_height_diameters": 3.0},
                     "vibration": {"cycles": 1, "envelope": "hann"},
                     "relaxation": {"max_s": 2e-3, "quiet_ratio": 1e-8}},
           "stages": [{"kind": "prepare"},
                      {"kind": "compact", "taps": 1, "amplitude_m": 3e-7},
                      {"kind": "null", "taps": cap, "until_quiet": 2, "check_every": 1},
                      {"kind": "gentle", "taps": 1}]}
    proto = protocol.from_dict(doc)
    s = Runner(proto, tmp_path / "r", RunOptions(progress=False)).run()
    assert s["status"] == "complete"
    rest = [t for t in s["taps"] if t["stage"] == "null"]
    quiet = [t["kinetic_energy_J"] < proto.scene.quiet_energy() for t in rest]
    assert [t["quiet"] for t in rest] == quiet
    stop = next((n for n in range(2, cap + 1) if all(quiet[n - 2:n])), cap)
    assert len(rest) == stop < cap  # a prepared pack comes to rest within a few taps
    entry = s["stages"][2]
    assert entry["until_quiet"] == 2 and entry["rested"] is True and entry["taps"] == stop
    gentle = [t for t in s["taps"] if t["stage"] == "gentle"]
    assert [t["index"] for t in gentle] == [1 + stop + 1]


@pytest.mark.parametrize("name", ["default", "aging", "aging-window", "fig1-compaction",
                                  "fig3-window"])
def test_shipped_taps_have_the_papers_peak_accelerations(name):
    """Whatever the drive frequency, strong taps are the paper's 300 nm and gentle ones its
    50 nm at 1 kHz in peak acceleration (a protocol at another frequency scales them)."""
    import dataclasses

    for _, proto in protocol.read_variants(name):
        vib = proto.scene.vibration
        paper = dataclasses.replace(vib, frequency_hz=1000.0)
        for st in proto.stages[1:]:
            if st.kind == "null":
                assert st.amplitude_m == 0.0 and vib.gamma(0.0) == 0.0
                continue
            want = paper.gamma(50e-9 if st.kind == "gentle" else 300e-9)
            assert vib.gamma(st.amplitude_m) == pytest.approx(want, rel=1e-9), (st.kind,)


def test_a_shipped_name_is_the_shipped_protocol_beside_a_directory_of_that_name(tmp_path,
                                                                               monkeypatch):
    (tmp_path / "fig3-window").mkdir()  # e.g. the run directory of `--out fig3-window`
    monkeypatch.chdir(tmp_path)
    assert protocol.resolve("fig3-window") == protocol.shipped()["fig3-window"]
    (tmp_path / "mine").mkdir()
    with pytest.raises(ConfigError):
        protocol.resolve("mine")


def test_a_key_added_later_keys_a_stage_only_when_set():
    """until_quiet came after runs were keyed: at its default it must leave every stage key
    and run hash as it was (the stage cache and resumable runs depend on them)."""
    from taplab.workflow.fields import inputs_only

    base = {"stages": [{"kind": "prepare"}, {"kind": "null", "taps": 6}]}
    plain = protocol.from_dict(base)
    assert "until_quiet" not in inputs_only(plain.stages[1])
    base["stages"][1]["until_quiet"] = 2
    rested = protocol.from_dict(base)
    assert inputs_only(rested.stages[1])["until_quiet"] == 2
    assert rested.stage_hash(1) != plain.stage_hash(1)
    assert rested.stage_hash(0) == plain.stage_hash(0)


def test_an_added_key_with_a_list_default_stays_out_of_the_hash_at_its_default():
    import dataclasses

    from taplab.workflow.fields import inputs_only, spec

    @dataclasses.dataclass(frozen=True)
    class Later:
        a: int = spec(1)
        extra: list = spec([1, 2], added=True)  # noqa: RUF009 (a field, as in workflow)

    assert inputs_only(Later()) == {"a": 1}
    assert inputs_only(Later(extra=[3])) == {"a": 1, "extra": [3]}
