"""The streaming dump reader on golden LIGGGHTS dumps (tests/data, see the READMEs there)."""

from __future__ import annotations

import gzip
import inspect
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from taplab.workflow.dumps import (
    PAIR_KEYWORDS,
    iter_local,
    local_layout,
    read_custom,
    read_local,
)
from taplab.workflow.errors import DataError, InputError

DATA = Path(__file__).parent / "data"
PAIRS = DATA / "pack" / "pairs_0.dump"
WALLS = DATA / "pack" / "walls_0.dump"
ATOMS = DATA / "pack" / "atoms_0.dump"
#: Values are written with %.12g: a sum or difference of printed values is exact to a few
#: units of 1e-12 relative to the largest term.
PRINT_RTOL = 1e-10


def _radius_of():
    a = read_custom(ATOMS)
    return dict(zip(a["id"].tolist(), a["radius"].tolist(), strict=True))


def test_pair_layout_matches_liggghts_physics():
    s = read_local(PAIRS)
    assert s.timestep == 450000 and len(s) == 479
    assert s["id_i"].dtype == np.int64 and s["periodic"].dtype == bool
    assert s["pos_i"].shape == (479, 3) and s["history"].shape == (479, 3)
    # force = normal + tangential part: true only if the three triplets are where we say
    scale = np.abs(s["force"]).max()
    assert np.allclose(s["force"], s["force_normal"] + s["force_tangential"], rtol=0,
                       atol=PRINT_RTOL * scale)
    # overlap = r_i + r_j - |x_j - x_i| for contacts inside the box (positions at 12 digits
    # of 3e-4 m: 3e-16 m, far below overlaps of ~1e-10 m; 1e-14 m leaves room for rounding)
    rad = _radius_of()
    ri = np.array([rad[i] for i in s["id_i"]])
    rj = np.array([rad[i] for i in s["id_j"]])
    inside = ~s["periodic"]
    dist = np.linalg.norm(s["pos_j"] - s["pos_i"], axis=1)
    assert np.allclose((ri + rj - dist)[inside], s["overlap"][inside], rtol=0, atol=1e-14)
    assert s["periodic"].sum() > 0  # the golden cell is periodic: the flag is exercised


def test_wall_layout():
    s = read_local(WALLS, kind="wall")
    assert len(s) == 33
    assert set(s["id_mesh"]) == {0}
    rad = _radius_of()
    r = np.array([rad[i] for i in s["id_particle"]])
    gap = np.linalg.norm(s["pos_contact"] - s["pos_particle"], axis=1)
    # the floor is the plane z = 0: the contact point lies on it, below the centre
    assert np.allclose(s["pos_contact"][:, 2], 0.0, atol=1e-15)
    assert np.allclose(r - gap, s["overlap"], rtol=0, atol=1e-14)


def test_keyword_order_is_liggghts_internal_order():
    # order.in asks for "delta contactArea history id pos"; the file holds pos first
    s = read_local(DATA / "order" / "pairs.dump",
                   keywords=("delta", "contactArea", "history", "id", "pos"))
    r = 22.5e-6
    d = np.linalg.norm(s["pos_j"] - s["pos_i"], axis=1)
    assert np.allclose(s["overlap"], 2 * r - d, rtol=1e-8)
    # spherical cap intersection of two equal spheres: pi (r^2 - (d/2)^2)
    assert np.allclose(s["contact_area"], np.pi * (r * r - d * d / 4), rtol=1e-8)
    assert s["id_i"].tolist() == [1] and s["id_j"].tolist() == [2]


def test_layout_widths():
    lay = local_layout(PAIR_KEYWORDS, "pair", n_columns=22)
    assert [n for n, *_ in lay] == ["pos_i", "pos_j", "id_i", "id_j", "periodic", "force",
                                    "force_normal", "force_tangential", "history", "overlap"]
    # a rolling-friction model keeps more history values: the width follows the count
    lay = local_layout(PAIR_KEYWORDS, "pair", n_columns=25, history_size=None)
    assert dict((n, w) for n, _, w, _ in lay)["history"] == 6
    with pytest.raises(InputError, match="keywords"):
        local_layout(("pos", "velocity"))


def test_gzip_equals_plain(tmp_path):
    gz = tmp_path / "p.dump.gz"
    with open(PAIRS, "rb") as src, gzip.open(gz, "wb") as dst:
        shutil.copyfileobj(src, dst)
    a, b = read_local(PAIRS), read_local(gz)
    assert a.columns.keys() == b.columns.keys()
    for k in a.columns:
        assert np.array_equal(a[k], b[k])


def test_streams_many_snapshots(tmp_path):
    text = PAIRS.read_text()
    big = tmp_path / "many.dump"
    big.write_text(text * 5)
    it = iter_local(big)
    assert inspect.isgenerator(it)
    snaps = [(s.index, len(s)) for s in it]
    assert snaps == [(k, 479) for k in range(5)]


def _lines():
    return PAIRS.read_text().splitlines(keepends=True)


def test_truncated_file_names_snapshot_and_line(tmp_path):
    lines = _lines()
    bad = tmp_path / "trunc.dump"
    bad.write_text("".join(lines) + "".join(lines[:100]))  # 2nd snapshot cut after 91 rows
    with pytest.raises(DataError) as e:
        list(iter_local(bad))
    msg = str(e.value)
    assert str(bad) in msg and "snapshot 1" in msg and f"line {len(lines) + 101}" in msg
    assert "truncated" in msg


def test_truncated_gzip_is_a_data_error(tmp_path):
    raw = gzip.compress(PAIRS.read_bytes() * 3)
    bad = tmp_path / "cut.dump.gz"
    bad.write_bytes(raw[: len(raw) * 2 // 3])  # the compressed stream ends mid-snapshot
    with pytest.raises(DataError, match=r"cut.dump.gz: snapshot \d, line \d+"):
        list(iter_local(bad))


def test_wrong_column_count_names_line(tmp_path):
    lines = _lines()
    lines[40] = " ".join(lines[40].split()[:-1]) + "\n"  # drop one value of file line 41
    bad = tmp_path / "short.dump"
    bad.write_text("".join(lines))
    with pytest.raises(DataError, match=r"snapshot 0, line 41: 21 columns, expected 22"):
        list(iter_local(bad))


def test_corrupted_value_names_line(tmp_path):
    lines = _lines()
    parts = lines[99].split()
    parts[10] = "1.2.3"
    lines[99] = " ".join(parts) + "\n"
    bad = tmp_path / "bad.dump"
    bad.write_text("".join(lines))
    with pytest.raises(DataError, match=r"snapshot 0, line 100: not a number"):
        list(iter_local(bad))


def test_keywords_not_matching_the_file(tmp_path):
    # the header names c_pairs[1..22]; these keywords give the compute 16 columns
    with pytest.raises(DataError, match=r"snapshot 0, line 9: column c_pairs\[17\] is beyond "
                                        r"the 16 columns"):
        list(iter_local(PAIRS, keywords=("pos", "id", "force", "history", "delta")))
    # inferring the history width accepts the file, as 9 history columns: the reader cannot
    # tell; taplab contacts refuses it (tests/test_contacts_cli.py, history not tangential)
    s = read_local(PAIRS, keywords=("pos", "id", "force", "history", "delta"),
                   history_size=None)
    assert s["history"].shape == (479, 9)


def test_custom_dump():
    s = read_custom(ATOMS)
    assert len(s) == 223
    assert s["id"].dtype == np.int64 and s["type"].dtype == np.int32
    assert s["position"].shape == (223, 3) and s["velocity"].shape == (223, 3)
    assert s["force"].shape == (223, 3)
    assert set(np.round(s["radius"] * 1e7).astype(int)) == {215, 235}  # 21.5 and 23.5 um
    frame = s.to_frame()
    assert {"position_x", "velocity_z", "radius", "id"} <= set(frame.columns)
    assert frame["position_z"].to_numpy().tolist() == s["position"][:, 2].tolist()


def test_frame_of_an_h5_group_keeps_units(tmp_path):
    import h5py
    from taplab.workflow.dumps import columns_frame
    from taplab.workflow.store import put

    s = read_local(PAIRS)
    with h5py.File(tmp_path / "x.h5", "w") as h5:
        put(h5, "pairs/force", s["force"], "N")
        put(h5, "pairs/id_i", s["id_i"], "1")
        frame = columns_frame(h5["pairs"])
    assert frame.attrs["units"]["force_y"] == "N" and len(frame) == 479


def _write_dump(path, rows: np.ndarray, timestep: int) -> None:
    n, m = rows.shape
    head = (f"ITEM: TIMESTEP\n{timestep}\nITEM: NUMBER OF ENTRIES\n{n}\n"
            "ITEM: BOX BOUNDS pp pp ff\n0 1\n0 1\n0 1\n"
            "ITEM: ENTRIES " + " ".join(f"c_c[{k + 1}]" for k in range(m)) + "\n")
    body = "".join(" ".join(repr(float(v)) for v in row) + "\n" for row in rows)
    with open(path, "a") as fh:
        fh.write(head + body)


@settings(max_examples=25, deadline=None)
@given(st.lists(st.integers(0, 30), min_size=1, max_size=4), st.integers(0, 2**31))
def test_roundtrip_random_snapshots(tmp_path_factory, sizes, seed):
    # repr() prints the shortest string that parses back to the same double: exact roundtrip
    rng = np.random.default_rng(seed)
    path = tmp_path_factory.mktemp("rt") / "r.dump"
    blocks = []
    for k, n in enumerate(sizes):
        rows = rng.normal(size=(n, 22)) * 10.0 ** rng.integers(-12, 3, size=(n, 22))
        rows[:, 6:8] = rng.integers(1, 10**6, size=(n, 2))
        rows[:, 8] = rng.integers(0, 2, size=n)
        _write_dump(path, rows, 1000 * k)
        blocks.append(rows)
    snaps = list(iter_local(path, check=False))  # random numbers are no contacts
    assert [s.timestep for s in snaps] == [1000 * k for k in range(len(sizes))]
    for s, rows in zip(snaps, blocks, strict=True):
        assert np.array_equal(s["pos_i"], rows[:, 0:3])
        assert np.array_equal(s["id_j"], rows[:, 7].astype(np.int64))
        assert np.array_equal(s["history"], rows[:, 18:21])
        assert np.array_equal(s["overlap"], rows[:, 21])
