"""What LIGGGHTS 3.8 writes in a contact dump, read back: every keyword, any column order.

The dumps are tests/data/contacts (made by the real LIGGGHTS from poly.in and clumps.in there,
see its README). Each test checks a column against physics or against another column that
LIGGGHTS derives it from, so a column read from the wrong place fails.
"""

from __future__ import annotations

import gzip
import zlib
from pathlib import Path

import numpy as np
import pytest
from taplab.analysis.contact_radii import branch_vectors
from taplab.workflow.dumps import (
    DEFAULT_KEYWORDS,
    KEYWORD_ORDER,
    TruncatedDumpError,
    compute_layout,
    header_columns,
    iter_custom,
    iter_local,
    parse_keywords,
    read_local,
)
from taplab.workflow.errors import DataError, InputError

DATA = Path(__file__).parent / "data" / "contacts"
#: the keywords of both computes of poly.in (every one but ms_id)
EVERY = ("pos", "vel", "id", "force", "force_normal", "force_tangential", "torque",
         "torque_normal", "torque_tangential", "history", "contactArea", "delta",
         "contactPoint", "heatFlux")
CLUMPS = ("pos", "id", "force_normal", "force_tangential", "history", "delta", "contactPoint",
          "ms_id")
#: printed with LIGGGHTS' default %g: 6 significant digits
G6 = 2e-5


def _atoms(path=DATA / "atoms.dump"):
    return {s.timestep: s for s in iter_custom(path)}


def _radius(atoms, ids):
    order = np.argsort(atoms["id"])
    pos = np.searchsorted(atoms["id"][order], ids)
    return atoms["radius"][order][pos]


def test_layout_is_liggghts_order_whatever_the_keyword_order():
    lay = compute_layout(tuple(reversed(EVERY)), "pair", 3)
    assert lay.width == 42
    starts = {f.name: f.columns[0] for f in lay.fields}
    assert starts["pos_i"] == 0 and starts["id_i"] == 12 and starts["history"] == 33
    assert starts["contact_area"] == 36 and starts["overlap"] == 37
    assert starts["contact_point"] == 38 and starts["heat_flux"] == 41  # heatFlux last
    with_ms = compute_layout((*EVERY, "ms_id"), "pair", 3)
    assert {f.name: f.columns for f in with_ms.fields}["ms_id_i"] == (41,)
    assert {f.name: f.columns for f in with_ms.fields}["heat_flux"] == (43,)
    assert [k for k, _ in KEYWORD_ORDER] == list(parse_keywords((*EVERY, "ms_id")))
    assert set(DEFAULT_KEYWORDS) <= {k for k, _ in KEYWORD_ORDER}


def test_bad_keywords_are_input_errors():
    with pytest.raises(InputError, match="velocity"):
        parse_keywords("pos,velocity")
    with pytest.raises(InputError, match="each keyword once"):
        parse_keywords("pos,pos")
    assert parse_keywords("verbose,delta") == ("delta",)


def test_header_names():
    assert header_columns(["c_pc[3]", "index", "c_pc[1]"]).columns == (2, None, 0)
    assert header_columns(["x", "c_pc[1]"]).compute is None
    with pytest.raises(ValueError, match="c_a, c_b"):
        header_columns(["c_a[1]", "c_b[2]"])
    with pytest.raises(ValueError, match="twice"):
        header_columns(["c_a[1]", "c_a[1]"])


def test_every_keyword_pair_columns_agree_with_physics():
    s = read_local(DATA / "pairs_all.dump.gz", EVERY)
    atoms = _atoms()[s.timestep]
    assert s.kind == "pair" and len(s) == 248 and not s.missing
    ri, rj = _radius(atoms, s["id_i"]), _radius(atoms, s["id_j"])
    d = branch_vectors(s["pos_i"], s["pos_j"], s.box, s.periodic)
    dist = np.linalg.norm(d, axis=1)
    assert s["periodic"].any()  # contacts across the periodic boundary are in the data
    # delta = r_i + r_j - |x_j - x_i|
    assert np.allclose(s["overlap"], ri + rj - dist, rtol=0, atol=G6 * 2 * ri.max())
    # force = force_normal + force_tangential, torque likewise; force_normal along x_j - x_i
    for total, a, b in (("force", "force_normal", "force_tangential"),
                        ("torque", "torque_normal", "torque_tangential")):
        assert np.allclose(s[total], s[a] + s[b], rtol=0, atol=G6 * np.abs(s[total]).max())
    n = d / dist[:, None]
    cross = np.linalg.norm(np.cross(s["force_normal"], n), axis=1)
    assert np.all(cross <= 1e-4 * np.linalg.norm(s["force_normal"], axis=1))
    # contact point on the branch vector, at r_i from x_i
    cp = branch_vectors(s["pos_i"], s["contact_point"], s.box, s.periodic)
    assert np.allclose(cp, n * ri[:, None], rtol=0, atol=G6 * 1e-3)
    # lens area of two intersecting spheres
    area = np.pi / 4 * ((ri + rj) ** 2 - dist ** 2) * (dist ** 2 - (ri - rj) ** 2) / dist ** 2
    assert np.allclose(s["contact_area"], area, rtol=1e-3)
    # the last column is the heat flux of fix heat/gran: (T_j - T_i) 4 k_i k_j / (k_i + k_j)
    # sqrt(A) with k = 1 W/(m K), so q / (2 sqrt(A)) is a temperature difference, and
    # temperature differences add up to zero around every triangle of contacts
    dt = dict(zip(zip(s["id_i"].tolist(), s["id_j"].tolist(), strict=True),
                  (s["heat_flux"] / (2 * np.sqrt(s["contact_area"]))).tolist(), strict=True))
    dt.update({(j, i): -v for (i, j), v in list(dt.items())})
    near: dict[int, set] = {}
    for i, j in dt:
        near.setdefault(i, set()).add(j)
    loops = [(a, b, c) for a, b in dt if a < b for c in near[a] & near[b] if c > b]
    assert len(loops) > 20 and np.abs(s["heat_flux"]).max() > 0
    scale = max(abs(v) for v in dt.values())
    assert all(abs(dt[a, b] + dt[b, c] + dt[c, a]) < 1e-3 * scale for a, b, c in loops)
    # tangential history is in the tangent plane
    h = s["history"]
    assert np.all(np.abs(np.sum(h * n, 1)) <= 1e-3 * np.linalg.norm(h, axis=1) + 1e-30)
    # velocities: the pack settles, speeds far below the landing speed of ~1e-2 m/s
    assert np.abs(s["vel_i"]).max() < 1e-3


def test_every_keyword_wall_columns():
    s = read_local(DATA / "walls_all.dump", EVERY, kind="wall")
    atoms = _atoms()[s.timestep]
    r = _radius(atoms, s["id_particle"])
    assert set(s["id_mesh"]) == {0} and set(s["id_triangle"]) <= {0, 1}
    assert np.allclose(s["pos_contact"][:, 2], 0.0) and np.all(s["vel_wall"] == 0)
    gap = np.linalg.norm(s["pos_particle"] - s["pos_contact"], axis=1)
    assert np.allclose(s["overlap"], r - gap, rtol=0, atol=G6 * r.max())
    assert np.allclose(s["contact_area"], np.pi * (r ** 2 - gap ** 2), rtol=1e-3)
    assert np.allclose(s["force"], s["force_normal"] + s["force_tangential"], rtol=0,
                       atol=G6 * np.abs(s["force"]).max())
    # LIGGGHTS does not write contactPoint for walls: not returned
    assert "contact_point" not in s.columns


def test_permuted_columns_and_label_read_the_same():
    a = list(iter_local(DATA / "pairs.dump.gz", EVERY))
    b = list(iter_local(DATA / "pairs_permuted.dump.gz", EVERY))  # other order, label CONTACTS
    assert [s.timestep for s in a] == [s.timestep for s in b] == [30000, 50000, 60000, 110000]
    for x, y in zip(a, b, strict=True):
        assert x.columns.keys() == y.columns.keys()
        for k in x.columns:
            assert np.array_equal(x[k], y[k]), k
    # a subset of the compute's columns: what is not dumped is named
    assert set(a[0].missing) == {"vel", "force", "torque", "torque_normal", "torque_tangential",
                                 "heatFlux"}
    assert a[0].sources["history"] == "c_pc[34] c_pc[35] c_pc[36]"


def test_ms_id_of_clumps():
    atoms = next(iter_custom(DATA / "clumps_atoms.dump"))
    body = dict(zip(atoms["id"].tolist(), atoms["mol"].tolist(), strict=True))
    p = read_local(DATA / "clumps_pairs.dump", CLUMPS)
    assert len(p) == 3
    assert p["ms_id_i"].tolist() == [body[i] for i in p["id_i"]]
    assert p["ms_id_j"].tolist() == [body[i] for i in p["id_j"]]
    # walls: LIGGGHTS writes the body into the second contactPoint column (add_wall_2)
    w = read_local(DATA / "clumps_walls.dump", CLUMPS, kind="wall")
    assert w["ms_id_particle"].tolist() == [body[i] for i in w["id_particle"]]
    assert w.sources["ms_id_particle"] == "c_wc[21]"


def test_kind_from_the_id_columns():
    assert next(iter_local(DATA / "walls.dump", EVERY, "auto")).kind == "wall"
    assert next(iter_local(DATA / "pairs.dump.gz", EVERY, "auto")).kind == "pair"
    with pytest.raises(DataError, match=r"walls.dump: snapshot 0, line 10: this is a wall "
                                        r"contact dump .* read as pair"):
        list(iter_local(DATA / "walls.dump", EVERY, "pair"))
    with pytest.raises(DataError, match="this is a pair contact dump"):
        list(iter_local(DATA / "pairs.dump.gz", EVERY, "wall"))


def _renamed(src: Path, dst: Path) -> Path:
    """The dump with column names that are not c_ID[k] (a file from another tool)."""
    opener = gzip.open if src.suffix == ".gz" else open
    with opener(src, "rt") as fh:
        lines = fh.read().splitlines(keepends=True)
    out = []
    for ln in lines:
        if ln.startswith("ITEM: ENTRIES"):
            ln = "ITEM: ENTRIES " + " ".join(f"v{k}" for k in range(len(ln.split()) - 2)) + "\n"
        out.append(ln)
    dst.write_text("".join(out))
    return dst


def test_header_fallback_is_the_whole_array_in_order(tmp_path):
    p = _renamed(DATA / "walls_all.dump", tmp_path / "renamed.dump")
    a, b = read_local(DATA / "walls_all.dump", EVERY, "wall"), read_local(p, EVERY, "wall")
    for k in a.columns:
        assert np.array_equal(a[k], b[k])
    with pytest.raises(DataError, match="42 columns in the header but keywords"):
        read_local(p, EVERY[:-1], "wall")


def test_shifted_columns_fail_the_checks(tmp_path):
    # a compute with vel read without it: the ids come from velocities
    with pytest.raises(DataError, match=r"line 10: field id \(c_wc\[7\] c_wc\[8\] c_wc\[9\]\)"):
        list(iter_local(DATA / "walls_all.dump", tuple(k for k in EVERY if k != "vel"), "auto",
                        history_size=None))
    # names that say nothing and no id keyword: "force" is read from the ids, and history
    # absorbs three columns; the sum check names the line and the columns
    p = _renamed(DATA / "pairs_all.dump.gz", tmp_path / "renamed.dump")
    with pytest.raises(DataError, match=r"snapshot 0, line 10, field force \(v12 v13 v14\): "
                                        r"force is not force_normal \+ force_tangential"):
        list(iter_local(p, tuple(k for k in EVERY if k != "id"), history_size=None))


def test_truncation_keeps_the_complete_snapshots(tmp_path):
    with gzip.open(DATA / "pairs.dump.gz", "rb") as fh:
        raw = fh.read()
    cut = tmp_path / "cut.dump"
    cut.write_bytes(raw[: len(raw) - 2000])  # inside the last snapshot's rows
    got = []
    with pytest.raises(TruncatedDumpError) as e:
        for s in iter_local(cut, EVERY):
            got.append(s.index)
    assert got == [0, 1, 2] and e.value.index == 3 and e.value.path == str(cut)
    assert "snapshot 3, line" in str(e.value) and "truncated" in str(e.value)
    # a file cut inside a header line is truncated too, not malformed
    cut.write_bytes(raw[: raw.index(b"ITEM: NUMBER", raw.index(b"50000")) + 8])
    with pytest.raises(TruncatedDumpError, match="snapshot 1"):
        list(iter_local(cut, EVERY))
    # and so is a gzipped stream that stops early
    gz = tmp_path / "cut.dump.gz"
    whole = gzip.compress(raw)
    gz.write_bytes(whole[: len(whole) * 3 // 4])
    got = []
    with pytest.raises(TruncatedDumpError) as e:
        for s in iter_local(gz, EVERY):
            got.append(s.index)
    # the same snapshots and line as the plain file cut where the stream stops
    rest = zlib.decompressobj(31).decompress(whole[: len(whole) * 3 // 4])
    cut.write_bytes(rest)
    plain = []
    with pytest.raises(TruncatedDumpError) as p:
        for s in iter_local(cut, EVERY):
            plain.append(s.index)
    assert got == plain and e.value.index == p.value.index
    assert e.value.line == rest.count(b"\n") + 1 == p.value.line


def test_custom_dump_with_diameter(tmp_path):
    text = (DATA / "atoms_first.dump").read_text().replace("radius", "diameter")
    p = tmp_path / "d.dump"
    p.write_text(text)
    a, b = next(iter_custom(DATA / "atoms_first.dump")), next(iter_custom(p))
    assert np.array_equal(b["radius"] * 2, b["diameter"])
    assert np.array_equal(a["radius"], b["radius"] * 2)  # the values were radii
