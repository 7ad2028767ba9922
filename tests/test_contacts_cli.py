"""``taplab contacts`` on contact dumps that taplab did not make (issue 14, point by point).

The dumps are those of tests/data/contacts (LIGGGHTS 3.8: a bidisperse pack with a second
batch inserted during the run and radii grown by fix adapt, every keyword, pair and wall
dumps of the same states; see its README) and dumps derived from them by
tests/dump_helpers.py (other columns, names, a cut file). Every wrong input must end with
exit code 2 and a message naming the file, the snapshot, the line and the field.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from dump_helpers import cut, read_lines, renamed, rows, run, subset
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from taplab.analysis import contact_radii as R
from taplab.analysis.contacts import Material, contact_forces, pair_effective_radius
from taplab.workflow.dumps import iter_local

DATA = Path(__file__).parent / "data" / "contacts"
PACK = Path(__file__).parent / "data" / "pack"
EVERY = "pos,vel,id,force,force_normal,force_tangential,torque,torque_normal,torque_tangential," \
        "history,contactArea,delta,contactPoint,heatFlux"
MAT = ["--friction", "0.5", "--youngs-modulus", "1e7", "--poisson", "0.25"]  # poly.in
PAIRS = DATA / "pairs.dump.gz"
#: the columns of taplab's own decks (pos id force_normal force_tangential history delta),
#: taken from the dumps of poly.in's compute with every keyword
PLAIN = [f"c_pc[{k}]" for k in (*range(1, 7), 13, 14, 15, *range(19, 25), 34, 35, 36, 38)]


@pytest.fixture
def plain(tmp_path):
    return subset(PAIRS, tmp_path / "plain.dump", PLAIN)


# 1 --------------------------------------------------------------------- mixed bead sizes


def test_1_exact_radii_from_the_dump_itself(capsys, plain):
    with_area, _ = rows(capsys, PAIRS, "--columns", EVERY, *MAT)
    network, err = rows(capsys, plain, "--columns", EVERY, *MAT)
    assert [r["radius_source"] for r in with_area["snapshots"]] == ["contactArea"] * 4
    assert [r["radius_source"] for r in network["snapshots"]] == ["network"] * 4
    for a, b in zip(with_area["snapshots"], network["snapshots"], strict=True):
        assert a["fraction_at_coulomb_limit"] == b["fraction_at_coulomb_limit"]
    # four contacts of the landing state close no triangle: estimated, with the bound
    assert [r["n_estimated_radii"] for r in network["snapshots"]] == [0, 4, 0, 0]
    assert "snapshot 1: R* of 4 of 70 contacts estimated" in err
    assert "high by up to 5.6 %" in err


def test_1_the_estimate_puts_resting_contacts_at_the_limit():
    # what taplab contacts did before: R* = (|x_j - x_i| + delta)/4 for every contact
    snap = list(iter_local(PAIRS, EVERY.split(",")))[-1]
    mat = Material(1e7, 0.25, 0.5)
    exact = contact_forces(mat, snap.columns, pair_r_eff=R.pair_radii(
        snap.columns, snap.box, snap.periodic).r_eff)
    est = contact_forces(mat, snap.columns,
                         pair_r_eff=pair_effective_radius(snap.columns, box=snap.box))
    assert exact.at_limit().mean() == pytest.approx(3 / 248)
    assert est.at_limit().mean() > 2 * exact.at_limit().mean()


# 2, 3 ------------------------------------------------------------------- atoms by time step


def test_2_atoms_matched_by_time_step(capsys):
    got, err = rows(capsys, PAIRS, "--columns", EVERY, *MAT, "--atoms", DATA / "atoms.dump")
    snaps = got["snapshots"]
    # atoms.dump holds states 0, 2 and 3 (grown radii): each contact snapshot takes its own
    assert [r["atoms_timestep"] for r in snaps] == [30000, None, 60000, 110000]
    assert [r["radius_source"] for r in snaps] == ["atoms", "contactArea", "atoms", "atoms"]
    assert "snapshot 1 (time step 50000): " in err and "has no snapshot at this step" in err
    # exact radii either way: the same contacts at the limit as from contactArea
    alone, _ = rows(capsys, PAIRS, "--columns", EVERY, *MAT)
    for a, b in zip(snaps, alone["snapshots"], strict=True):
        assert a["fraction_at_coulomb_limit"] == b["fraction_at_coulomb_limit"]
        assert a["mean_fn"] == b["mean_fn"]
    # every particle is counted: rattlers that touch nothing lower Z
    assert [r["n_particles"] for r in snaps] == [77, 66, 117, 117]  # 66: touching ones
    assert snaps[3]["coordination"] < alone["snapshots"][3]["coordination"]


def test_3_particles_inserted_after_the_atoms_snapshot(capsys):
    first = DATA / "atoms_first.dump"  # state 0 only, before the second batch
    rc, out, err = run(capsys, PAIRS, "--columns", EVERY, *MAT, "--atoms", first,
                       "--atoms-any-step")
    assert rc == 2 and len(out.splitlines()) == 2  # the header and snapshot 0
    assert "pairs.dump.gz: snapshot 1, line " in err and "field id_" in err
    assert "is not in snapshot 0 (time step 30000) of " in err and "inserted later" in err
    # without --atoms-any-step the later snapshots take their radii from the contacts
    got, err = rows(capsys, PAIRS, "--columns", EVERY, *MAT, "--atoms", first)
    assert [r["radius_source"] for r in got["snapshots"]][1:] == ["contactArea"] * 3


# 4 ---------------------------------------------------------------- what each statistic needs


def test_4_missing_keywords_named_before_any_row(capsys, tmp_path):
    no_ft = subset(PAIRS, tmp_path / "noft.dump", [c for c in PLAIN if c not in (
        "c_pc[22]", "c_pc[23]", "c_pc[24]")])
    rc, out, err = run(capsys, no_ft, "--columns", EVERY, *MAT)
    assert rc == 2 and out == ""
    assert "noft.dump: snapshot 0, line 9 (the column header): raw force ratio needs " \
           "force_tangential" in err
    # the keyword list itself lacks it: refused before any file is read
    rc, out, err = run(capsys, PACK / "pairs_0.dump", "--columns",
                       "pos,id,force,force_normal,history,delta", "--history-size", "6", *MAT)
    assert rc == 2 and out == ""
    assert "--columns = 'pos,id,force,force_normal,history,delta' is not allowed; expected the " \
           "keywords of a compute that holds what the statistics need: raw force ratio needs " \
           "force_tangential" in err
    # no pos and no --atoms: R* has no source
    no_pos = subset(PAIRS, tmp_path / "nopos.dump", PLAIN[6:])
    rc, out, err = run(capsys, no_pos, "--columns", EVERY, *MAT)
    assert rc == 2 and out == ""
    assert "fraction at the Coulomb limit needs --atoms" in err
    got, err = rows(capsys, no_pos, "--columns", EVERY, *MAT, "--atoms", DATA / "atoms.dump")
    assert [r["radius_source"] for r in got["snapshots"]] == ["atoms", "none", "atoms", "atoms"]
    # the snapshot without atoms has nothing to take radii from: no number, and a warning
    assert got["snapshots"][1]["fraction_at_coulomb_limit"] is None  # JSON has no NaN
    assert "snapshot 1 (time step 50000): no radii for its contacts" in err


# 5 --------------------------------------------------------------------- the header's names


def test_5_columns_in_another_order_give_the_same_statistics(capsys):
    a, _ = rows(capsys, PAIRS, "--columns", EVERY, *MAT)
    b, _ = rows(capsys, DATA / "pairs_permuted.dump.gz", "--columns", EVERY, *MAT)
    for x, y in zip(a["snapshots"], b["snapshots"], strict=True):
        x.pop("file"), y.pop("file")
        assert x == y


def test_5_names_that_are_not_compute_columns_mean_the_fixed_layout(capsys, tmp_path):
    # the permuted columns under meaningless names: read in LIGGGHTS' order, which they are
    # not; the data checks refuse the result
    bad = renamed(DATA / "pairs_permuted.dump.gz", tmp_path / "renamed.dump")
    rc, _, err = run(capsys, bad, "--columns", "pos,id,force_normal,force_tangential,history,"
                       "contactArea,delta,contactPoint", *MAT)
    assert rc == 2 and "renamed.dump: snapshot 0, line 10" in err


# 6 ---------------------------------------------------------------------- pair or wall dump


def test_6_wall_and_pair_dumps_told_apart(capsys):
    rc, _, err = run(capsys, DATA / "walls.dump", "--columns", EVERY, *MAT, "--kind", "pair")
    assert rc == 2 and "walls.dump: snapshot 0, line 10: this is a wall contact dump" in err
    rc, _, err = run(capsys, PAIRS, "--columns", EVERY, *MAT, "--kind", "wall")
    assert rc == 2 and "this is a pair contact dump" in err
    got, _ = rows(capsys, DATA / "walls.dump", "--columns", EVERY, *MAT)
    assert {r["kind"] for r in got["snapshots"]} == {"wall"}
    assert [r["n_wall_contacts"] for r in got["snapshots"]] == [14, 12, 12, 16]


# 7 --------------------------------------------------------------------- inferred history


def test_7_history_that_absorbed_other_columns_is_refused(capsys):
    # taplab's golden pack without force in the keywords: force is read as force_normal,
    # force_normal as force_tangential, and the inferred history (6 values) starts with the
    # tangential force, which is not perpendicular to what is read as the normal force
    rc, out, err = run(capsys, PACK / "pairs_0.dump", "--columns",
                       "pos,id,force_normal,force_tangential,history,delta", "--history-size",
                       "0", "--friction", "0.5", "--youngs-modulus", "1e8", "--poisson", "0.25")
    assert rc == 2 and out == ""
    assert "the history is not a tangential displacement" in err
    assert "pairs_0.dump: snapshot 0, line " in err and "field history (c_pairs[16]" in err
    # every keyword but torque: history starts with torque_tangential (perpendicular to the
    # normal too), which is no spring: the tangential force is not along it
    keys = EVERY.replace("torque,", "")
    rc, out, err = run(capsys, DATA / "pairs_all.dump.gz", "--columns", keys,
                       "--history-size", "0", *MAT)
    assert rc == 2 and "tangential force is along -history on only" in err
    # and with the right keywords the width is inferred as 3
    got, _ = rows(capsys, DATA / "pairs_all.dump.gz", "--columns", EVERY, "--history-size",
                  "0", *MAT)
    assert got["snapshots"][0]["n_contacts"] == 248


def test_7_wrong_material_is_refused(capsys):
    # poly.in's first state moves: E twice the run's is caught by the spring cap
    for flag, value, what in (("--youngs-modulus", "2e7",
                               "the k_t of the material given is at least 2 times the run's"),
                              ("--friction", "0.4", "slide at |F_t| / |F_n| = 0.5"),
                              ("--friction", "0.6", "not at --friction 0.6")):
        args = dict(zip(MAT[::2], MAT[1::2], strict=True))
        args[flag] = value
        rc, _, err = run(capsys, PAIRS, "--columns", EVERY,
                           *[x for kv in args.items() for x in kv])
        assert rc == 2 and what in err, err
        rc, _, err = run(capsys, PAIRS, "--columns", EVERY,
                         *[x for kv in args.items() for x in kv], "--no-check")
        assert rc == 0 and "warning" in err


# 8 ----------------------------------------------------------------------- truncated file


def test_8_truncated_file_keeps_its_complete_snapshots(capsys, tmp_path):
    part = cut(PAIRS, tmp_path / "running.dump", 3000)
    got, err = rows(capsys, part, "--columns", EVERY, *MAT)
    assert [r["index"] for r in got["snapshots"]] == [0, 1, 2]
    assert got["files"][0]["incomplete"]["snapshot"] == 3
    assert "running.dump: snapshot 3, line" in err and "left out" in err
    assert got["warnings"] and "truncated" in got["warnings"][0]
    rc, _, err = run(capsys, part, "--columns", EVERY, *MAT, "--strict")
    assert rc == 2 and "snapshot 3" in err


# 9 ------------------------------------------------------------------------- every keyword


def test_9_every_keyword(capsys):
    got, _ = rows(capsys, DATA / "pairs_all.dump.gz", DATA / "walls_all.dump", "--columns",
                  EVERY, *MAT)
    assert [(r["kind"], r["n_contacts"]) for r in got["snapshots"]] == [("pair", 248),
                                                                        ("wall", 16)]
    # ms_id (multisphere clumps): accepted, and the clumps' contacts pass the checks
    keys = "pos,id,force_normal,force_tangential,history,delta,contactPoint,ms_id"
    got, _ = rows(capsys, DATA / "clumps_pairs.dump", "--walls", DATA / "clumps_walls.dump",
                  "--columns", keys, *MAT, "--no-check")
    assert got["snapshots"][0]["n_contacts"] == 3 + 9


# 10 ----------------------------------------------------------------- several files, walls


def test_10_several_files_one_table(capsys):
    rc, out, err = run(capsys, PAIRS, DATA / "walls.dump", "--columns", EVERY, *MAT)
    assert rc == 0
    lines = out.splitlines()
    assert lines[0].split()[:3] == ["file", "snap", "timestep"]
    files = [ln.split()[0] for ln in lines[1:]]
    snaps = [int(ln.split()[1]) for ln in lines[1:]]
    assert files == [str(PAIRS)] * 4 + [str(DATA / "walls.dump")] * 4
    assert snaps == [0, 1, 2, 3, 0, 1, 2, 3]
    assert "--walls FILE joins" in err


def test_10_walls_of_the_same_state_hold_beads(capsys):
    alone, _ = rows(capsys, PAIRS, "--columns", EVERY, *MAT)
    both, _ = rows(capsys, PAIRS, "--walls", DATA / "walls.dump", "--columns", EVERY, *MAT)
    for a, b in zip(alone["snapshots"], both["snapshots"], strict=True):
        assert b["kind"] == "pair+wall" and b["walls_index"] == a["index"]
        assert b["n_pair_contacts"] == a["n_contacts"] and b["n_wall_contacts"] > 0
        held = [r["n_particles"] * (1 - r["rattler_fraction"]) for r in (a, b)]
        assert held[1] > held[0]  # beads on the floor are held, not rattlers


# every wrong input: exit 2, no traceback


def test_wrong_inputs_exit_2(capsys, tmp_path):
    cases = [
        ([tmp_path / "none.dump", *MAT], "none.dump"),
        ([PAIRS, "--columns", "pos,velocity", *MAT], "velocity"),
        ([PAIRS, "--columns", EVERY, "--friction", "-1", *MAT[2:]], "--friction = -1.0"),
        ([PAIRS, "--columns", EVERY, *MAT, "--atoms", PAIRS], "expected 'ITEM: NUMBER OF ATOMS'"),
        ([PAIRS, "--columns", EVERY, *MAT, "--atoms", DATA / "walls_all.dump"], "NUMBER OF ATOMS"),
        ([PAIRS, *MAT], "column c_pc[23] is beyond the 22 columns"),
        ([PAIRS, "--columns", EVERY, *MAT, "--walls", PAIRS], "this is a pair contact dump"),
    ]
    for args, what in cases:
        rc, _, err = run(capsys, *args)
        assert rc == 2 and what in err, (args, err)


# the golden dumps are what LIGGGHTS writes


@pytest.mark.liggghts
@pytest.mark.slow
def test_the_decks_give_the_golden_dumps(tmp_path, liggghts_bin, capsys):
    import gzip

    for name in ("floor.stl", "poly.in"):
        shutil.copy(DATA / name, tmp_path / name)
    subprocess.run([liggghts_bin, "-in", "poly.in", "-log", "log", "-screen", "/dev/null"],
                   cwd=tmp_path, check=True, timeout=600)
    with gzip.open(PAIRS, "rb") as fh:
        assert (tmp_path / "pairs.dump").read_bytes() == fh.read()
    assert (tmp_path / "walls.dump").read_bytes() == (DATA / "walls.dump").read_bytes()
    fresh, _ = rows(capsys, tmp_path / "pairs.dump", "--walls", tmp_path / "walls.dump",
                    "--atoms", tmp_path / "atoms.dump", "--columns", EVERY, *MAT)
    assert np.isfinite([r["fraction_at_coulomb_limit"] for r in fresh["snapshots"]]).all()


# no input makes a traceback


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.data())
def test_damaged_dumps_end_in_exit_0_or_2(tmp_path, capsys, data):
    lines = read_lines(data.draw(st.sampled_from([DATA / "walls.dump", PAIRS])))
    how = data.draw(st.sampled_from(["cut", "token", "drop", "copy", "swap"]))
    k = data.draw(st.integers(0, len(lines) - 1))
    if how == "cut":
        text = "".join(lines)[: data.draw(st.integers(0, sum(map(len, lines))))]
    else:
        parts = lines[k].split()
        if how == "token" and parts:
            parts[data.draw(st.integers(0, len(parts) - 1))] = data.draw(st.sampled_from(
                ["nan", "inf", "-1", "0", "1e300", "x", "", "1.5", "99999999", "ITEM:"]))
            lines[k] = " ".join(parts) + "\n"
        elif how == "drop":
            del lines[k]
        elif how == "copy":
            lines.insert(k, lines[k])
        else:
            j = data.draw(st.integers(0, len(lines) - 1))
            lines[k], lines[j] = lines[j], lines[k]
        text = "".join(lines)
    path = tmp_path / "damaged.dump"
    path.write_text(text)
    rc, _, err = run(capsys, path, "--columns", EVERY, *MAT,
                     *data.draw(st.sampled_from([[], ["--json"], ["--strict"], ["--no-check"],
                                                 ["--history-size", "0"]])))
    assert rc in (0, 2), err
