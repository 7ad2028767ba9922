"""``taplab contacts`` on a damped pack grown by ``fix adapt`` (tests/data/contacts/damped.in).

While the beads grow they push each other apart, and the normal dashpot (restitution 0.3)
takes a large part of the Hertz spring off |F_n|: the median |F_n| / (k_n delta) of the
growing states is 0.68-0.72, which an earlier check took for a wrong Young's modulus. The
material given must be accepted on every form of the dump (the columns of the issue's
compute, with contactPoint, with contactPoint and no contactArea, with or without the atoms
dump, cut inside its last snapshot), and a Young's modulus 10x off either way must be refused
with exit 2, by the spring cap in the growing states and by the contacts at rest in the
settled one. Expected values are computed here from the dump and the deck's material, not by
the code under test.
"""

from __future__ import annotations

import dataclasses
import gzip
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from dump_helpers import cut, read_lines, rows, run, snapshots, subset
from taplab.analysis import contact_checks
from taplab.analysis.contacts import Material
from taplab.workflow.dumps import iter_custom, iter_local

DATA = Path(__file__).parent / "data" / "contacts"
PAIRS = DATA / "damped_pairs.dump.gz"
ATOMS = DATA / "damped_atoms.dump.gz"
#: the deck's compute; without contactPoint (its last 3 columns) it is the issue's compute
KEYS = "pos,id,force,force_normal,force_tangential,history,contactArea,delta,contactPoint"
ISSUE_KEYS = KEYS.removesuffix(",contactPoint")
ISSUE_COLUMNS = [f"c_pc[{k}]" for k in range(1, 24)]
E, NU, MU = 5e6, 0.45, 0.5  # damped.in
MAT = ["--friction", str(MU), "--youngs-modulus", str(E), "--poisson", str(NU)]
STEPS = [45000, 50000, 55000, 85000]  # three growing states, then settled


def material(e: float = E) -> list[str]:
    return ["--friction", str(MU), "--youngs-modulus", f"{e:g}", "--poisson", str(NU)]


def by_hand():
    """Per snapshot: |F_n| / (k_n delta), k_t |history| / (mu |F_n|), |F_t| / (mu |F_n|),
    with the radii of the atoms dump and the Hertz-Mindlin stiffnesses written out here."""
    y_eff = E / (2 * (1 - NU ** 2))
    g_eff = E / (4 * (2 - NU) * (1 + NU))
    atoms = {a.timestep: a for a in iter_custom(ATOMS)}
    out = []
    for snap in iter_local(PAIRS, KEYS.split(",")):
        a = atoms[snap.timestep]
        radius = dict(zip(a["id"].tolist(), np.asarray(a["radius"], float).tolist(),
                          strict=True))
        c = snap.columns
        ri = np.array([radius[int(i)] for i in c["id_i"]])
        rj = np.array([radius[int(j)] for j in c["id_j"]])
        branch = c["pos_j"] - c["pos_i"]
        length = np.diff(snap.box, axis=1)[:, 0]
        branch[:, :2] -= length[:2] * np.rint(branch[:, :2] / length[:2])  # periodic x, y
        root = np.sqrt(ri * rj / (ri + rj) * c["overlap"])
        fn = np.linalg.norm(c["force_normal"], axis=1)
        out.append({
            # the force on i points to j: the dashpot pulls harder than the spring pushes
            "pulled": np.sum(c["force_normal"] * branch, axis=1) > 0,
            "geometry": np.abs(ri + rj - np.linalg.norm(branch, axis=1) - c["overlap"]),
            "spring": fn / (4 / 3 * y_eff * root * c["overlap"]),
            "mobilisation": 8 * g_eff * root * np.linalg.norm(c["history"], axis=1) / (MU * fn),
            "cap": np.linalg.norm(c["force_tangential"], axis=1) / (MU * fn),
        })
    return out


@pytest.fixture
def variants(tmp_path):
    """The forms of the dump that must be accepted: (file, keywords, radius source)."""
    issue = subset(PAIRS, tmp_path / "issue.dump", ISSUE_COLUMNS)
    point = subset(PAIRS, tmp_path / "point.dump",
                   [c for c in ISSUE_COLUMNS if c != "c_pc[22]"]
                   + ["c_pc[24]", "c_pc[25]", "c_pc[26]"])
    return [(issue, ISSUE_KEYS, "contactArea"), (PAIRS, KEYS, "contactArea"),
            (point, KEYS, "contactPoint")]


def test_the_dashpot_keeps_fn_below_the_spring_while_the_beads_grow():
    hand = by_hand()
    for s in hand:  # the overlaps are those of the radii, to the rounding of the positions
        # (%g: 6 digits, 5e-10 m per coordinate near 1e-4 m)
        assert s["geometry"].max() < 3 * 5e-10
    medians = [float(np.median(s["spring"])) for s in hand]
    assert all(0.55 < m < 0.75 for m in medians[:3]), medians  # an earlier check refused 0.83
    assert medians[3] == pytest.approx(1.0, abs=1e-3)
    # while the beads grow the dashpot even pulls some contacts together
    assert [int(s["pulled"].sum()) for s in hand] == [38, 17, 21, 0]


def test_the_grown_pack_is_accepted_in_every_form(capsys, variants):
    hand = by_hand()
    expected = [float(np.mean(s["mobilisation"] >= 1 - 1e-3)) for s in hand]
    for path, keys, source in variants:
        for extra, sources in (([], [source] * 4), (["--atoms", ATOMS], ["atoms"] * 4)):
            got, err = rows(capsys, path, "--columns", keys, *MAT, *extra)
            assert err == "" and got["warnings"] == []
            snaps = got["snapshots"]
            assert [r["timestep"] for r in snaps] == STEPS
            assert [r["radius_source"] for r in snaps] == sources
            # the Coulomb statistics are those written out by hand from the same numbers
            assert [r["fraction_at_coulomb_limit"] for r in snaps] == pytest.approx(expected)
            assert expected[0] > 0.3 and expected[3] < 0.1  # sliding while growing, not after
            unchecked, _ = rows(capsys, path, "--columns", keys, *MAT, *extra, "--no-check")
            assert unchecked["snapshots"] == snaps


def test_the_spring_cap_holds_on_every_contact_of_the_grown_pack():
    # LIGGGHTS writes |F_t| = mu |F_n| exactly where k_t |history| exceeds mu |F_n| (the
    # cap of the force it writes), and k_t |history| <= mu |F_n| everywhere else
    for s in by_hand():
        capped = np.abs(s["cap"] - 1) < 3e-5
        assert capped.sum() >= 5
        assert s["mobilisation"][capped].min() > 1 - 1e-4
        assert s["mobilisation"][~capped].max() < 1 + 1e-4


def bound(err: str, word: str) -> float:
    found = re.search(rf"is {word} ([0-9.e+-]+) times the run's", err)
    assert found, err
    return float(found.group(1))


@pytest.mark.parametrize("factor", [10.0, 0.1])
def test_a_youngs_modulus_10x_off_is_caught_while_the_pack_grows(capsys, factor, variants):
    for path, keys, _ in variants:
        rc, out, err = run(capsys, path, "--columns", keys, *material(E * factor))
        assert rc == 2 and out == ""
        assert f"{path}: snapshot 0, line " in err and "field history" in err
        assert "--youngs-modulus or --poisson (or --friction) is not the run's" in err
        if factor > 1:  # uncapped contacts above the cap: the stiffness is at least ...
            assert 9.5 < bound(err, "at least") <= 10.0
        else:  # capped contacts below it: ... at most
            assert 0.1 <= bound(err, "at most") < 0.105
        rc, out, err = run(capsys, path, "--columns", keys, *material(E * factor),
                           "--no-check")
        assert rc == 0 and len(out.splitlines()) == 5 and "warning" in err


@pytest.mark.parametrize("factor", [10.0, 0.1])
def test_a_youngs_modulus_10x_off_is_caught_by_the_contacts_at_rest(capsys, tmp_path,
                                                                    factor):
    settled = snapshots(PAIRS, tmp_path / "settled.dump", {3})
    rc, _, err = run(capsys, settled, "--columns", KEYS, *material(E * factor))
    assert rc == 2 and "settled.dump: snapshot 0, line " in err
    found = re.search(r"(\d+) of (\d+) contacts share \|F_n\| = ([0-9.e+-]+) k_n delta", err)
    assert found, err
    assert int(found.group(1)) > 0.2 * int(found.group(2))
    assert float(found.group(3)) == pytest.approx(1 / factor, rel=1e-3)
    # the message gives the run's E back
    assert float(re.search(r"its E is ([0-9.e+-]+) Pa", err).group(1)) == pytest.approx(E, 1e-3)
    got, _ = rows(capsys, settled, "--columns", KEYS, *MAT)
    assert [r["timestep"] for r in got["snapshots"]] == [85000]


def test_which_rule_speaks_where():
    # growing: no contacts at rest, so no statement on the normal spring, but the cap;
    # settled: both (6 capped contacts are enough to show the cap)
    wrong = Material(10 * E, NU, MU)
    right = Material(E, NU, MU)
    for snap in iter_local(PAIRS, KEYS.split(",")):
        r_eff = radii_of(snap)
        assert contact_checks.check_spring(snap, right, r_eff) == []
        problems = contact_checks.check_spring(snap, wrong, r_eff)
        rest = [p for p in problems if "contacts share |F_n|" in p]
        cap = [p for p in problems if "above mu |F_n|" in p]
        assert len(cap) == 1
        assert len(rest) == (1 if snap.timestep == STEPS[-1] else 0), problems
        assert len(problems) == len(rest) + len(cap)


def radii_of(snap):
    """R* of each contact of ``snap`` from the atoms dump at its time step."""
    atoms = next(a for a in iter_custom(ATOMS) if a.timestep == snap.timestep)
    radius = dict(zip(atoms["id"].tolist(), atoms["radius"].tolist(), strict=True))
    ri = np.array([radius[int(i)] for i in snap["id_i"]])
    rj = np.array([radius[int(j)] for j in snap["id_j"]])
    return ri * rj / (ri + rj)


def test_cohesion_left_out_of_the_cap_is_not_a_wrong_material():
    # LIGGGHTS' sjkr cohesion (tangential_reduce off, its default) adds -k A along the normal
    # to the force written but caps the spring at mu |F_n| without it: the golden snapshots
    # as that model would write them, with k = 3e3 J/m^3 (about a third of |F_n|)
    right = Material(E, NU, MU)
    for snap in iter_local(PAIRS, KEYS.split(",")):
        c = dict(snap.columns)
        branch = c["pos_j"] - c["pos_i"]
        length = np.diff(snap.box, axis=1)[:, 0]
        branch[:, :2] -= length[:2] * np.rint(branch[:, :2] / length[:2])
        apart = -branch / np.linalg.norm(branch, axis=1)[:, None]  # repulsion on i
        c["force_normal"] = c["force_normal"] - 3e3 * c["contact_area"][:, None] * apart
        sticky = dataclasses.replace(snap, columns=c)
        r_eff = radii_of(snap)
        assert contact_checks.check_spring(sticky, right, r_eff) == []
        # without the cohesion the same snapshot is judged, and passes, on its capped contacts
        assert contact_checks.check_spring(snap, right, r_eff) == []


def test_a_cut_copy_keeps_its_complete_snapshots(capsys, tmp_path):
    issue = subset(PAIRS, tmp_path / "issue.dump", ISSUE_COLUMNS)
    lines = read_lines(issue)
    last = max(k for k, line in enumerate(lines) if line.startswith("ITEM: TIMESTEP"))
    rows_last = lines[last + 9:]
    # cut half-way through the last snapshot, inside its 124th row
    keep = len(rows_last) // 2
    drop = sum(map(len, rows_last[keep:])) + len(rows_last[keep - 1]) // 2
    part = cut(issue, tmp_path / "running.dump", drop)
    got, err = rows(capsys, part, "--columns", ISSUE_KEYS, *MAT, "--atoms", ATOMS)
    assert [r["timestep"] for r in got["snapshots"]] == STEPS[:3]
    assert got["files"][0]["incomplete"]["snapshot"] == 3
    assert f"{part}: snapshot 3, line " in err and "left out" in err
    assert "file ends after 123 of 249 rows (truncated)" in err
    rc, out, err = run(capsys, part, "--columns", ISSUE_KEYS, *MAT, "--strict")
    assert rc == 2 and f"{part}: snapshot 3, line " in err
    assert len(out.splitlines()) == 4  # the header and the three complete snapshots


@pytest.mark.liggghts
def test_the_deck_gives_the_golden_dumps(tmp_path, liggghts_bin):
    for name in ("floor.stl", "damped.in"):
        shutil.copy(DATA / name, tmp_path / name)
    subprocess.run([liggghts_bin, "-in", "damped.in", "-log", "log", "-screen", "/dev/null"],
                   cwd=tmp_path, check=True, timeout=600)
    for made, kept in (("damped_pairs.dump", PAIRS), ("damped_atoms.dump", ATOMS)):
        with gzip.open(kept, "rb") as fh:
            assert (tmp_path / made).read_bytes() == fh.read()


def without_rows(src: Path, dst: Path, drop) -> Path:
    """A one-snapshot dump without the rows whose index is in ``drop`` (the count mended)."""
    lines = read_lines(src)
    head = next(k for k, line in enumerate(lines) if line.startswith(("ITEM: ENTRIES",
                                                                       "ITEM: CONTACTS")))
    count = next(k for k, line in enumerate(lines) if line.startswith("ITEM: NUMBER OF"))
    body = [row for k, row in enumerate(lines[head + 1:]) if k not in drop]
    lines[count + 1] = f"{len(body)}\n"
    dst.write_text("".join(lines[:head + 1] + body))
    return dst


def test_a_snapshot_that_cannot_tell_the_material_says_so(capsys, tmp_path):
    # each growing state is tested by the cap, the settled one by the cap and its contacts
    # at rest; a growing state without its capped contacts (and none at rest) tests neither,
    # and a modulus 10x off then passes: the survey must say that E and nu went unchecked
    got, err = rows(capsys, PAIRS, "--columns", KEYS, *MAT, "--atoms", ATOMS)
    assert [r["material_checked"] for r in got["snapshots"]] == ["cap"] * 3 + ["cap+rest"]
    assert got["files"][0]["material_checked"] == 4 and err == ""
    first = snapshots(PAIRS, tmp_path / "first.dump", {0})
    snap = next(iter_local(first, KEYS.split(",")))
    c = snap.columns
    capped = np.abs(np.linalg.norm(c["force_tangential"], axis=1)
                    / (MU * np.linalg.norm(c["force_normal"], axis=1)) - 1) < 3e-5
    assert capped.sum() >= 5
    bare = without_rows(first, tmp_path / "bare.dump", set(np.flatnonzero(capped).tolist()))
    for e in (E, 10 * E):
        got, err = rows(capsys, bare, "--columns", KEYS, *material(e), "--atoms", ATOMS)
        assert [r["material_checked"] for r in got["snapshots"]] == ["none"]
        assert got["files"][0]["material_checked"] == 0
        assert "bare.dump: no snapshot has 5 contacts at the Coulomb cap" in err
        assert "the material given was not checked" in err
        assert len(got["warnings"]) == 1
