"""Campaign files: cells become the packs `taplab run --replicas` would make; bad input exits 2."""

from __future__ import annotations

from pathlib import Path

import pytest
from taplab.workflow import campaign as cp
from taplab.workflow import protocol, replicas
from taplab.workflow.campaign_schedule import parse_duration
from taplab.workflow.cli import main
from taplab.workflow.errors import InputError

TINY = Path(__file__).parent / "data" / "campaign" / "tiny.toml"


def test_shipped_campaigns_load_and_every_cell_has_a_protocol():
    names = cp.shipped()
    assert {"convergence"} <= set(names)
    for name in names:
        camp = cp.read(name)
        for c in camp.cells:
            assert camp.protocol(c, c.packs).stages[0].kind == "prepare"


def test_a_cells_pack_k_is_replica_k_of_its_protocol():
    """Pack K's seed and hash are replica K's, so a set run by hand is the campaign's."""
    camp = cp.read("convergence")
    doc, src = protocol.load_document("aging-window")
    protocol.set_path(doc, "stages[5].taps", 150, src)
    proto = protocol.from_dict(doc, src)
    for k in (1, 2, 4):
        want = replicas.members(proto, 4)[k - 1][1]
        got = camp.protocol("base", k)
        assert got.run_hash() == want.run_hash()
        assert got.stages[0].seed == replicas.seed_of(proto.stages[0].seed, k)
    # the replicas.json of a set started by hand before the campaign existed
    assert camp.protocol("base", 2).run_hash() == "62d9f562f84a30cd"


def test_a_knob_cell_shares_the_base_cells_compacted_pack():
    camp = cp.read("convergence")
    for cell, first_own in (("dt0.3", 4), ("dt0.6", 4), ("cycles16", 4), ("stiff1GPa", 3)):
        a, b = camp.protocol(cell, 3), camp.protocol("base", 3)
        same = [a.stage_hash(i) == b.stage_hash(i) for i in range(len(a.stages))]
        assert same == [i < first_own for i in range(len(a.stages))], cell
    dt, _ = protocol.stage_timestep(camp.protocol("dt0.6", 1), 5)
    rayleigh = camp.protocol("dt0.6", 1).scene.beads.rayleigh_time_s(1e8)
    assert dt <= 0.6 * rayleigh < 1.001 * dt


def test_a_campaign_file_protocol_is_found_beside_it():
    camp = cp.read(str(TINY))
    assert [c.name for c in camp.cells] == ["base", "dt0.3"]
    assert camp.protocol("dt0.3", 2).stages[4].dt_fraction == 0.3


def _write(tmp_path: Path, cells: str) -> Path:
    p = tmp_path / "c.toml"
    p.write_text('name = "c"\n' + cells)
    return p


@pytest.mark.parametrize(("cells", "field", "allowed"), [
    ('[[cells]]\nname = "a"\nprotocol = "tiny"\npacks = 0\n', "cells[0].packs", "[1"),
    ('[[cells]]\nname = "a/b"\nprotocol = "tiny"\n', "cells[0].name", "'/'"),
    ('[[cells]]\nname = "a"\nprotocol = "tiny"\n[[cells]]\nname = "a"\nprotocol = "tiny"\n',
     "cells[1].name", "no other cell"),
    ('[[cells]]\nname = "a"\nprotocol = "tiny"\nbase = "zz"\n', "cells[0].base", "another"),
    ('[[cells]]\nname = "a"\nprotocol = "tiny"\nset = { "stages[9].taps" = 3 }\n',
     "cells[0].set.stages[9].taps", "existing key"),
    ('[[cells]]\nname = "a"\nprotocol = "tiny"\nset = { "stages[1].taps" = -3 }\n',
     "stages[1].taps", "[0"),
    ('[[cells]]\nname = "a"\nprotocol = "fig3-aging"\n', "cells[0].member", "taps=20"),
    ('[[cells]]\nname = "a"\nprotocol = "tiny"\nmember = "taps=2"\n', "cells[0].member",
     "no sweep"),
    ('[[cells]]\nname = "a"\nprotocol = "nonesuch"\n', "cells[0].protocol", "nonesuch"),
    ('[[cells]]\nname = "a"\nprotocol = "tiny"\ncolour = 1\n', "cells[0].colour", "known"),
    ("", "cells", "at least one"),
])
def test_bad_cells_name_field_value_and_range(tmp_path, cells, field, allowed):
    with pytest.raises(InputError) as err:
        cp.read(_write(tmp_path, cells))
    assert err.value.field == field
    assert allowed in str(err.value)


def test_unknown_campaign_cell_and_pack_exit_2(tmp_path, capsys):
    assert main(["campaign", "status", "nonesuch", "--ledger", str(tmp_path)]) == 2
    assert "CAMPAIGN = 'nonesuch'" in capsys.readouterr().err
    assert main(["campaign", "run", "convergence", "--budget", "1h", "--cell", "zz",
                 "--ledger", str(tmp_path), "--runs", str(tmp_path)]) == 2
    assert "--cell = 'zz'" in capsys.readouterr().err
    assert main(["campaign", "run", "convergence", "--budget", "1h", "--cell", "base",
                 "--pack", "5", "--ledger", str(tmp_path), "--runs", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "--pack = 5" in err and "[1, 4]" in err


@pytest.mark.parametrize(("text", "seconds"), [
    ("90m", 5400), ("8h", 28800), ("1h30m", 5400), ("2.5h", 9000), ("3600s", 3600),
    ("3600", 3600), ("1d", 86400), (" 45M ", 2700)])
def test_budgets_as_durations(text, seconds):
    assert parse_duration(text) == pytest.approx(seconds)


@pytest.mark.parametrize("text", ["", "soon", "1h-5m", "0m", "h", "-3h", "1.5.2h"])
def test_a_budget_that_is_not_a_duration_names_budget(text, tmp_path, capsys):
    with pytest.raises(InputError) as err:
        parse_duration(text)
    assert err.value.field == "--budget"
    assert main(["campaign", "run", "convergence", "--budget", text or "''",
                 "--ledger", str(tmp_path), "--runs", str(tmp_path)]) == 2


def test_packs_sharing_a_preparation_wait_only_while_it_is_computed(tmp_path):
    """fig3's members of one pack share its preparation: while one computes it another
    would wait on the stage cache, holding a core; once cached they run side by side."""
    from taplab.workflow import campaign_schedule as cs

    camp = cp.read("fig3")
    tasks = cs.missing(camp, [], tmp_path)
    by = {(t.cell.name, t.pack): t for t in tasks}
    loose, mid, other = by[("taps=0", 3)], by[("taps=20", 3)], by[("taps=20", 2)]
    assert loose.proto.stage_hash(0) == mid.proto.stage_hash(0) != other.proto.stage_hash(0)
    pending = [mid, other]
    hour = 3600.0
    speed = 1.7e6
    assert loose.left_steps / speed < 10 * hour and mid.left_steps / speed < 10 * hour
    not_yet, cached = (lambda t: False), (lambda t: True)
    assert cs.next_task(pending, [loose], 10 * hour, speed, False, not_yet) is other
    assert cs.next_task(pending, [loose], 10 * hour, speed, False, cached) is mid
    assert cs.next_task([mid], [loose], 10 * hour, speed, False, not_yet) is None
    # the budget: a pack whose estimate exceeds what is left is not started unless asked
    short = 0.5 * mid.left_steps / speed
    assert cs.next_task([mid], [], short, speed, False, cached) is None
    assert cs.next_task([mid], [], short, speed, True, cached) is mid


def test_the_stages_a_knob_shares_with_its_base_in_the_cache_are_not_counted_as_left(
        tmp_path, monkeypatch):
    """A knob's pack K fetches the stages it shares with its base's pack K from the stage
    cache: run here after the base, it costs only the stages the knob changes."""
    import json

    from taplab.workflow import campaign_schedule as cs
    from taplab.workflow import stagecache

    monkeypatch.setenv("TAPLAB_CACHE", str(tmp_path / "cache"))
    camp = cp.read("fig3")
    cell = camp.cell("taps=120-1GPa")
    proto = camp.protocol(cell, 2)
    n = cp.n_particles(proto)
    before = {t.pack: t.left_steps for t in cs.missing(camp, [], tmp_path / "runs",
                                                       cell=cell.name)}
    # stages 0-2 (prepare, compact, rest at 10 MPa) cached, as the base's pack 2 leaves them;
    # stage 3 (the rest at the knob's 1 GPa) is the knob's own, and stage 4 sits behind it
    steps = {0: [0], 1: [1000, 2000], 2: [300, 300, 300]}
    for i in (*steps, 4):
        stage = tmp_path / f"stage{i}" / "seg0000"
        stage.mkdir(parents=True)
        taps = [{"index": j, "steps": s} for j, s in enumerate(steps.get(i, [7777]))]
        (stage / "record.json").write_text(json.dumps({"taps": taps}))
        if i != 4:
            stagecache.store(stagecache.cache_root(), proto.stage_hash(i), stage.parent)
    stagecache.store(stagecache.cache_root(), "not-this-pack", tmp_path / "stage4")
    cached = n * (2000 + 300 + 300)  # tap index 0 is the state before the first tap
    assert cs.done_in_cache(proto, n) == cached
    after = {t.pack: t.left_steps for t in cs.missing(camp, [], tmp_path / "runs",
                                                      cell=cell.name)}
    assert after[2] == pytest.approx(before[2] - cached, rel=1e-12)
    assert after[1] == before[1] and after[3] == before[3]  # other packs, other preparations


def test_the_runs_root_is_the_option_else_taplab_runs_else_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.delenv("TAPLAB_RUNS", raising=False)
    assert cp.runs_root(None) == Path("runs")
    monkeypatch.setenv("TAPLAB_RUNS", str(tmp_path / "elsewhere"))
    assert cp.runs_root(None) == tmp_path / "elsewhere"
    assert cp.runs_root(tmp_path / "given") == tmp_path / "given"
    # `status` finds a pack under way where $TAPLAB_RUNS says runs live
    camp = cp.read("convergence")
    under_way = cp.pack_dir(tmp_path / "elsewhere", camp, "base", 2)
    under_way.mkdir(parents=True)
    (under_way / "summary.json").write_text('{"status": "running"}')
    ledger_dir = tmp_path / "ledger"
    ledger_dir.mkdir()
    assert main(["campaign", "status", "convergence", "--ledger", str(ledger_dir)]) == 0
    out = capsys.readouterr().out
    assert f"base: pack(s) 2 under way in {tmp_path / 'elsewhere'}" in out
