"""Rendering and VTK export of rest states, on a synthetic run directory.

The run is synthetic (a jittered lattice built with numpy, not a LIGGGHTS pack): the tests
check geometry, colour scales, reading and the images, not physics of the pile.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np
import pytest
from taplab.analysis import scene_render
from taplab.analysis import scenes as sc
from taplab.analysis.pipeline import render as cr
from taplab.analysis.pipeline import runview as rv
from taplab.workflow import store
from taplab.workflow.cli import main
from taplab.workflow.errors import InputError

RADIUS = 22.5e-6  # m, a 45 µm bead
REF_DIR = Path(__file__).parent / "data" / "render_ref"


def make_synthetic_run(root: Path, shape: tuple[int, int, int] = (6, 4, 8),
                       taps: tuple[int, ...] = (0, 1, 2, 5), seed: int = 7,
                       slid_mask: bool = True) -> Path:
    """Write a SYNTHETIC run directory following workflow/layout.py.

    Beads sit on a jittered simple-cubic lattice of spacing 2.1 R with radii R (1 ± 0.02) and
    jitter ±0.01 R, so no two overlap (2.1 R - 2 sqrt(3) 0.01 R > 2 x 1.02 R). "Contacts" join
    lattice neighbours; |f_n| is exponential with a mean growing with depth, like a pile under
    gravity. Between kept states each bead moves by an affine part (1e-4 strain) plus ~5 nm of
    random motion. Ids are stored shuffled, and /analysis/yields/TTTTTT marks ~5 % of the
    pair contacts as slid and ~2 % of all contacts as new, as ``taplab analyze`` lays them out
    (unless ``slid_mask`` is False).
    """
    rng = np.random.default_rng(seed)
    nx, ny, nz = shape
    spacing = 2.1 * RADIUS
    grid = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                    axis=-1).reshape(-1, 3)
    pos0 = (grid + 0.5) * spacing + rng.uniform(-0.01, 0.01, grid.shape) * RADIUS
    n = len(pos0)
    radius = RADIUS * (1.0 + rng.uniform(-0.02, 0.02, n))
    ids = rng.permutation(n).astype(np.int64) + 1
    lin = np.arange(n).reshape(nx, ny, nz)
    pairs = np.concatenate([
        np.column_stack([lin[:-1].ravel(), lin[1:].ravel()]),
        np.column_stack([lin[:, :-1].ravel(), lin[:, 1:].ravel()]),
        np.column_stack([lin[:, :, :-1].ravel(), lin[:, :, 1:].ravel()]),
    ])
    height = nz * spacing
    root.mkdir(parents=True, exist_ok=True)
    cell = {"window_x_m": nx * spacing, "window_y_m": ny * spacing,
            "fill_height_m": height, "walls": ["bottom", "y_lo", "y_hi"]}
    store.write_json_atomic(root / "params.json", {
        "synthetic": True,
        "protocol": {"name": "synthetic", "gentle_taps": max(taps), "amplitude_m": 50e-9},
        "scene": {"cell": cell, "beads": {"diameter_m": 2 * RADIUS,
                                     "youngs_modulus_pa": 1e7, "poisson_ratio": 0.25,
                                     "friction": 0.5}},
    })
    store.write_json_atomic(root / "summary.json", {
        "n_particles": n, "phi_final": 0.52, "taps": [{"tap": t, "phi": 0.52} for t in taps]})
    pos = pos0.copy()
    strain = np.array([[0, 0, 0], [0, 0, 0], [0, 0, -1e-4]])
    with h5py.File(root / "run.h5", "w") as h5:
        h5.attrs["synthetic"] = True
        prev = None
        for k, tap in enumerate(taps):
            if prev is not None:
                steps = tap - prev
                pos = pos + steps * (pos0 @ strain.T + rng.normal(0.0, 5e-9, pos.shape))
            prev = tap
            g = h5.create_group(f"states/{tap:06d}")
            g.attrs.update(tap=tap, stage="gentle", timestep=1000 * tap, time_s=1e-3 * tap)
            p = g.create_group("particles")
            store.put(p, "id", ids, "1")
            store.put(p, "type", np.ones(n, np.int32), "1")
            store.put(p, "position", pos, "m")
            store.put(p, "radius", radius, "m")
            store.put(p, "velocity", rng.normal(0, 1e-6 * (k + 1), (n, 3)), "m/s")
            store.put(p, "loaded", (pos0[:, 2] > height - 3 * RADIUS).astype(np.int8), "1")
            c = g.create_group("pairs")
            depth = (height - 0.5 * (pos[pairs[:, 0], 2] + pos[pairs[:, 1], 2])) / height
            fmag = rng.exponential(1e-7 * (1.0 + 2.0 * depth))
            dirn = pos[pairs[:, 1]] - pos[pairs[:, 0]]
            dirn /= np.linalg.norm(dirn, axis=1)[:, None]
            store.put(c, "id_i", ids[pairs[:, 0]], "1")
            store.put(c, "id_j", ids[pairs[:, 1]], "1")
            store.put(c, "pos_i", pos[pairs[:, 0]], "m")
            store.put(c, "pos_j", pos[pairs[:, 1]], "m")
            store.put(c, "force_normal", -fmag[:, None] * dirn, "N")
            store.put(c, "force_tangential", np.zeros((len(pairs), 3)), "N")
            store.put(c, "force", -fmag[:, None] * dirn, "N")
            store.put(c, "history", np.zeros((len(pairs), 3)), "m")
            store.put(c, "overlap", np.zeros(len(pairs)), "m")
            w = g.create_group("walls")
            bottom = np.flatnonzero(grid[:, 2] == 0)
            store.put(w, "id_particle", ids[bottom], "1")
            store.put(w, "id_mesh", np.zeros(len(bottom), np.int64), "1")
            store.put(w, "id_triangle", np.zeros(len(bottom), np.int64), "1")
            contact = pos[bottom] - np.array([0.0, 0.0, 1.0]) * radius[bottom, None]
            store.put(w, "pos_contact", contact, "m")
            store.put(w, "pos_particle", pos[bottom], "m")
            wf = np.zeros((len(bottom), 3))
            wf[:, 2] = rng.exponential(3e-7, len(bottom))
            store.put(w, "force_normal", wf, "N")
            store.put(w, "force_tangential", np.zeros_like(wf), "N")
            store.put(w, "force", wf, "N")
            if slid_mask:
                a = h5.create_group(f"analysis/yields/{tap:06d}")
                store.put(a, "slid", rng.random(len(pairs)) < 0.05, "1")
                store.put(a, "slid_walls", np.zeros(len(bottom), bool), "1")
                store.put(a, "created", rng.random(len(pairs) + len(bottom)) < 0.02, "1")
    return root


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_synthetic_run(tmp_path_factory.mktemp("synthetic") / "run")


@pytest.fixture(scope="module")
def render_ok() -> None:
    ok, why = scene_render.can_render()
    if not ok:
        pytest.skip(f"no off-screen OpenGL context on this machine: {why}")


def _pairs_fn(h5: h5py.File, tap: int) -> np.ndarray:
    g = h5[f"states/{tap:06d}"]
    return np.concatenate([np.linalg.norm(g["pairs/force_normal"][()], axis=1),
                           np.linalg.norm(g["walls/force_normal"][()], axis=1)])


# ------------------------------------------------------------------------- pure geometry


def test_tube_points_lie_at_their_radius_from_the_axis() -> None:
    rng = np.random.default_rng(0)
    p0 = rng.normal(size=(50, 3))
    p1 = p0 + rng.normal(size=(50, 3))
    p1[0] = p0[0] + [1.0, 0.0, 0.0]  # along x: the helper-vector branch
    r = rng.uniform(0.01, 0.2, 50)
    sides = 7
    geo = sc.tube_mesh(p0, p1, r, sides=sides, scalars=r)
    pts = geo["points"].reshape(50, 2, sides, 3)
    t = (p1 - p0) / np.linalg.norm(p1 - p0, axis=1)[:, None]
    rel = pts[:, 0] - p0[:, None, :]
    along = np.einsum("kjx,kx->kj", rel, t)
    dist = np.linalg.norm(rel - along[..., None] * t[:, None, :], axis=-1)
    # Pure float arithmetic on O(1) numbers: 1e-12 is ~1e4 ulp of slack.
    np.testing.assert_allclose(dist, np.repeat(r[:, None], sides, axis=1), rtol=1e-12)
    np.testing.assert_allclose(along, 0.0, atol=1e-12)
    assert geo["faces"].size == 50 * sides * 5
    np.testing.assert_allclose(np.linalg.norm(geo["normals"], axis=1), 1.0, rtol=1e-12)
    assert geo["scalars"].shape == (50 * 2 * sides,)


def test_tube_radius_is_linear_in_normal_force_with_a_floor() -> None:
    scale = sc.ColourRange(0.0, 2e-6, "f_n", "N")
    r = sc.force_radius(np.array([2e-6, 1e-6, 5e-7, 4e-6, 0.0]), scale, r_max=1.0)
    # Linear up to the top of the run's scale, clipped above it, 5 % floor below:
    # exact arithmetic on these values, so 1e-12.
    np.testing.assert_allclose(r, [1.0, 0.5, 0.25, 1.0, 0.05], rtol=1e-12)


def test_remove_affine_keeps_only_the_non_affine_motion() -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform(0, 1e-3, (400, 3))
    a = np.array([[1e-4, 2e-5, 0], [0, -3e-5, 0], [1e-5, 0, -2e-4]])
    noise = rng.normal(0, 5e-9, x.shape)
    u = x @ a.T + np.array([1e-8, -2e-8, 3e-8]) + noise
    res = sc.remove_affine(x, u)
    # The residual is the noise minus its own least-squares affine part: with 400 points and
    # 12 fitted coefficients per component that part is ~sqrt(12/400) = 17 % of the noise rms.
    assert np.sqrt(np.mean((res - noise) ** 2)) < 0.3 * 5e-9
    # A purely affine field leaves nothing (to round-off of 1e-7 m displacements).
    assert np.abs(sc.remove_affine(x, x @ a.T)).max() < 1e-18


def test_clip_and_coordination() -> None:
    pts = np.array([[0, 0, 0], [0, 1, 0], [0, 2, 0.0]])
    clip = sc.Clip("y", 1.0, "above")
    assert clip.mask(pts).tolist() == [False, True, True]
    assert sc.Clip("y", 1.0, "below").mask(pts).tolist() == [True, False, False]
    z = sc.coordination(4, np.array([0, 0, 1]), np.array([1, 2, 2]))
    assert z.tolist() == [2.0, 2.0, 2.0, 0.0]
    with pytest.raises(ValueError, match="clip axis"):
        sc.Clip("w", 0.0)


def test_colour_range_of_a_flat_field_is_padded() -> None:
    c = sc.ColourRange(3.0, 3.0, "Z", "1")
    assert c.lo < 3.0 < c.hi
    assert c.title == "Z"
    assert sc.ColourRange(0.0, 1.0, "f_n", "N").title == "f_n [N]"


# ------------------------------------------------------------------------- reading a run


def test_cell_box_follows_params_and_lists_the_walls(run_dir: Path) -> None:
    params = store.read_json(run_dir / "params.json")
    cell = params["scene"]["cell"]
    with rv.RunView(run_dir) as run:
        box = run.box()
    assert box.lo[:2] == (0.0, 0.0)
    np.testing.assert_allclose(box.hi, [cell["window_x_m"], cell["window_y_m"],
                                        cell["fill_height_m"]], rtol=1e-12)
    assert box.walls == ("bottom", "y_lo", "y_hi")
    assert set(sc.wall_quads(box)) == {"bottom", "y_lo", "y_hi"}


def test_force_scale_is_fixed_over_the_run_and_cached(run_dir: Path) -> None:
    with h5py.File(run_dir / "run.h5") as h5:
        taps = sorted(int(k) for k in h5["states"])
        per_tap = [np.percentile(_pairs_fn(h5, t), rv.SCALE_PERCENTILE["force"]) for t in taps]
        mean = np.mean(np.concatenate([_pairs_fn(h5, t) for t in taps]))
    with rv.RunView(run_dir) as run:
        rng = rv.colour_ranges(run, "force")
        # The same numbers from the same float64 data: only summation order differs.
        assert rng["hi"] == pytest.approx(max(per_tap), rel=1e-12)
        assert rng["mean"] == pytest.approx(mean, rel=1e-12)
        # Per-tap scales differ by tens of percent; one run-wide scale is the point.
        assert max(per_tap) / min(per_tap) > 1.01
        cache = json.loads((run.scene_dir / rv.RANGES_FILE).read_text())
        assert cache["force"]["hi"] == pytest.approx(rng["hi"], rel=1e-15)
        for tap in taps:
            _, spec = cr.prepare(run, tap, cr.RenderOptions("forces"))
            assert (spec.colour.lo, spec.colour.hi) == (0.0, rng["hi"])


def test_displacement_matches_beads_by_id_and_removes_the_affine_part(run_dir: Path) -> None:
    with h5py.File(run_dir / "run.h5") as h5:
        a, b = h5["states/000002/particles"], h5["states/000005/particles"]
        assert (a["id"][()] == b["id"][()]).all()
        lab = b["position"][()] - a["position"][()]
    with rv.RunView(run_dir) as run:
        u_lab = rv.displacement(run, 5, 2, affine=True)
        u_rel = rv.displacement(run, 5, 2)
    # Same float64 subtraction: exact up to round-off of 1e-4 m coordinates.
    np.testing.assert_allclose(u_lab, lab, atol=1e-18)
    # The synthetic pile compacts by 1e-4 strain per tap along z over 3 taps: ~1e-4 x 3 x
    # 0.4 mm = 1.1e-7 m at the top. The random part is one 5 nm draw times the 3 taps, so
    # 15 nm per component; the rms of 576 values is good to ~3 % (1 / sqrt(2 x 576)) and the
    # 12-coefficient affine fit removes ~1 % more: 0.85 .. 1.1 of 15 nm.
    assert np.abs(u_lab[:, 2]).max() > 5e-8
    rms = np.sqrt(np.mean(u_rel ** 2))
    assert 0.85 * 15e-9 < rms < 1.1 * 15e-9
    assert np.sqrt(np.mean(u_lab ** 2)) > 1.5 * rms


def test_tap_ranges_pick_kept_states_only() -> None:
    kept = [0, 1, 2, 5, 10, 20]
    assert cr.tap_range("all", kept) == kept
    assert cr.tap_range("1:10", kept) == [1, 2, 5, 10]
    assert cr.tap_range("0:20:2", kept) == [0, 2, 10]
    assert cr.tap_range(":2", kept) == [0, 1, 2]
    with pytest.raises(InputError, match="--taps"):
        cr.tap_range("30:40", kept)


def test_bad_input_names_field_value_and_allowed(run_dir: Path,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["render", str(run_dir), "--tap", "3"]) == 2
    err = capsys.readouterr().err
    assert "--tap" in err and "3" in err and "0, 1, 2, 5" in err
    assert main(["render", str(run_dir), "--clip-at", "1.5"]) == 2
    assert "--clip-at" in capsys.readouterr().err
    assert main(["render", str(run_dir / "nowhere")]) == 2
    assert main(["render", str(run_dir), "--scene", "displacement", "--tap", "0"]) == 2
    assert main(["render", str(run_dir), "--movie", str(run_dir / "m.avi")]) == 2


def test_vtk_export_round_trips_through_meshio_and_pyvista(run_dir: Path,
                                                            tmp_path: Path) -> None:
    import meshio
    import pyvista as pv

    with rv.RunView(run_dir) as run:
        files = cr.export_vtk(run, [0, 5], tmp_path)
    assert {f.name for f in files} >= {"beads_000005.vtu", "contacts_000005.vtp", "cell.vtp",
                                       "beads.pvd", "contacts.pvd", "units.json"}
    with h5py.File(run_dir / "run.h5") as h5:
        g = h5["states/000005"]
        pos, rad = g["particles/position"][()], g["particles/radius"][()]
        loaded = g["particles/loaded"][()]
        fn = np.linalg.norm(g["pairs/force_normal"][()], axis=1)
        fw = np.linalg.norm(g["walls/force_normal"][()], axis=1)
        slid = g.file["analysis/yields/000005/slid"][()]
    beads = meshio.read(tmp_path / "beads_000005.vtu")
    # Binary float64 in VTK XML: the values come back bit for bit.
    np.testing.assert_array_equal(beads.points, pos)
    np.testing.assert_array_equal(beads.point_data["radius"], rad)
    np.testing.assert_array_equal(beads.point_data["loaded"], loaded)  # the overburden's beads
    assert 0 < loaded.sum() < loaded.size
    contacts = pv.read(tmp_path / "contacts_000005.vtp")
    assert contacts.n_cells == len(fn) + len(fw)  # pairs, then wall contacts
    np.testing.assert_array_equal(contacts.cell_data["force_normal_magnitude"],
                                  np.concatenate([fn, fw]))
    np.testing.assert_array_equal(contacts.cell_data["wall"].astype(bool),
                                  np.arange(len(fn) + len(fw)) >= len(fn))
    np.testing.assert_array_equal(contacts.cell_data["slid"][:len(fn)].astype(bool), slid)
    series = pv.get_reader(tmp_path / "beads.pvd")
    assert list(series.time_values) == [0.0, 5.0]
    assert json.loads((tmp_path / "units.json").read_text())["force_normal_magnitude"] == "N"


# ------------------------------------------------------------------------- rendering


def _not_blank(img: np.ndarray) -> None:
    grey = np.asarray(img, dtype=float).mean(axis=2)
    # A white background with a scene on it: more than 5 % of the pixels are not background
    # and the grey levels spread (a blank or single-colour frame has std ~0).
    assert (grey < 240).mean() > 0.05
    assert grey.std() > 10.0


@pytest.mark.render
@pytest.mark.parametrize("scene", sc.SCENES)
def test_every_scene_renders_a_non_blank_image(run_dir: Path, render_ok: None,
                                               scene: str, tmp_path: Path) -> None:
    from PIL import Image

    with rv.RunView(run_dir) as run:
        frame, spec = cr.prepare(run, 5, cr.RenderOptions(scene, size=(240, 240)))
    stats = scene_render.render_png(frame, spec, tmp_path / "f.png", (240, 240))
    img = np.asarray(Image.open(tmp_path / "f.png").convert("RGB"))
    assert img.shape == (240, 240, 3)
    _not_blank(img)
    # The default clip at mid-thickness keeps 2 of the 4 bead layers along y, before any
    # glyph is built: exactly half of the 192 beads.
    assert stats["beads"] == 96


@pytest.mark.render
def test_colour_bar_and_mapper_carry_the_run_range_not_the_frame_range(
        run_dir: Path, render_ok: None) -> None:
    import pyvista as pv

    with rv.RunView(run_dir) as run:
        run_hi = rv.colour_ranges(run, "force")["hi"]
        for tap in (1, 5):
            frame, spec = cr.prepare(run, tap, cr.RenderOptions("forces", min_force=0.0))
            frame_hi = np.percentile(frame.force_n, rv.SCALE_PERCENTILE["force"])
            plotter = scene_render.offscreen_plotter((120, 120))
            try:
                scene_render.draw(plotter, frame, spec)
                bars = list(plotter.scalar_bars.values())
                assert len(bars) == 1
                lut_range = bars[0].GetLookupTable().GetRange()
                ranges = [a.mapper.scalar_range for a in plotter.actors.values()
                          if isinstance(a, pv.Actor) and a.mapper is not None
                          and a.mapper.scalar_visibility]
                cam = np.array([plotter.camera.position, plotter.camera.focal_point,
                                plotter.camera.up])
            finally:
                plotter.close()
            # The scale is the run's, exactly, whatever this frame's own spread.
            assert lut_range == pytest.approx((0.0, run_hi), rel=1e-12)
            assert ranges and all(r == pytest.approx((0.0, run_hi), rel=1e-12) for r in ranges)
            assert frame_hi <= run_hi * (1 + 1e-12)
            if tap == 1:
                first_cam = cam
            else:
                # The camera depends on the walls only: frames line up pixel for pixel.
                np.testing.assert_allclose(cam, first_cam, rtol=1e-12)


@pytest.mark.render
def test_imposters_and_glyphs_cover_the_same_pixels(run_dir: Path, render_ok: None) -> None:
    with rv.RunView(run_dir) as run:
        frame, spec = cr.prepare(run, 5, cr.RenderOptions("pile", clip_axis=None))
    masks = []
    for style in ("glyph", "imposter"):
        spec.bead_style = style
        img = scene_render.render_image(frame, spec, (200, 200))
        masks.append(np.asarray(img, float).mean(axis=2) < 200)
    # Both draw spheres of the true radius: silhouettes agree except along the rim, where
    # the 12-sided glyph polygon and the exact imposter differ by about a pixel (measured
    # 0.24 % of the frame, beads covering 45 %). An imposter of the diameter, not the
    # radius, would cover 4 x the area: far beyond 3 %.
    assert (masks[0] != masks[1]).mean() < 0.03


def reference_frame() -> tuple[sc.Frame, sc.SceneSpec]:
    """Deterministic 3 x 2 x 3 lattice of beads coloured by height: no random numbers."""
    g = np.stack(np.meshgrid(np.arange(3), np.arange(2), np.arange(3), indexing="ij"),
                 axis=-1).reshape(-1, 3)
    pos = (g + 0.5) * 2.1 * RADIUS
    rad = np.full(len(pos), RADIUS)
    box = sc.Box((0.0, 0.0, 0.0), tuple(float(v) for v in np.array([3, 2, 3]) * 2.1 * RADIUS),
                 ("bottom", "y_lo", "y_hi"))
    frame = sc.Frame(pos, rad, bead_field=pos[:, 2])
    spec = sc.SceneSpec("pile", box, sc.ColourRange(0.0, box.hi[2], "height z", "m"),
                        bead_style="glyph")
    return frame, spec


REF_PNG = REF_DIR / "pile_lattice_160.png"


@pytest.mark.render
def test_reference_image(render_ok: None) -> None:
    from PIL import Image

    frame, spec = reference_frame()
    img = scene_render.render_image(frame, spec, (160, 160)).astype(float)
    ref = np.asarray(Image.open(REF_PNG).convert("RGB"), dtype=float)
    assert img.shape == ref.shape
    diff = np.abs(img - ref).max(axis=2)
    # Same Mesa build: bit-identical. Measured regressions against this reference: a 2 degree
    # camera turn moves 3.4 % of the pixels by > 40 levels (mean 4.2), dropping the two side
    # walls gives a mean of 4.6, a colour scale twice as wide 14 % (mean 13.7), imposters in
    # place of glyphs 12 % (13.2). Another Mesa build or a GPU is expected to move only
    # anti-aliased rims and text, below these (not measured: one machine here).
    assert (diff > 40).mean() < 0.03
    assert diff.mean() < 4.0


@pytest.mark.render
def test_cli_writes_png_movie_and_vtk(run_dir: Path, render_ok: None, tmp_path: Path) -> None:
    from PIL import Image

    png = tmp_path / "forces.png"
    assert main(["render", str(run_dir), "--scene", "forces", "--tap", "2",
                 "--out", str(png), "--size", "200x160"]) == 0
    with Image.open(png) as im:
        assert im.size == (200, 160)
    gif = tmp_path / "disp.gif"
    assert main(["render", str(run_dir), "--scene", "displacement", "--movie", str(gif),
                 "--taps", "0:5", "--size", "120x120", "--vtk", str(tmp_path / "vtk")]) == 0
    with Image.open(gif) as im:
        # Kept states 1, 2, 5: the first state (0) has no previous one to move from.
        assert im.n_frames == 3
    assert (tmp_path / "vtk" / "beads_000005.vtu").is_file()
    # VTK files alone, for a range of states, without rendering anything.
    assert main(["render", str(run_dir), "--vtk", str(tmp_path / "v2"), "--vtk-only",
                 "--taps", "1:2"]) == 0
    assert sorted(p.name for p in (tmp_path / "v2").glob("beads_*.vtu")) == [
        "beads_000001.vtu", "beads_000002.vtu"]
    assert not list(tmp_path.glob("v2/*.png"))
    assert main(["render", str(run_dir), "--vtk-only"]) == 2


# ------------------------------------------------------------------------- a real run


@pytest.fixture
def real_run(tiny_run: Path, tmp_path: Path) -> Path:
    """A private copy of the session's tiny LIGGGHTS run (rendering writes a scale cache)."""
    import shutil

    dst = tmp_path / "tiny"
    shutil.copytree(tiny_run, dst)  # with stages/: run.h5 links to their states.h5
    return dst


@pytest.mark.liggghts
@pytest.mark.render
def test_real_run_contacts_scenes_vtk_and_report(real_run: Path, render_ok: None) -> None:
    from taplab.analysis.pipeline import report

    with rv.RunView(real_run) as run:
        taps = run.taps()
        last = taps[-1]
        box = run.box()
        p0, p1, fn = rv.contact_segments(run, last)
        n_pairs = len(run.read(last, "pairs", "id_i"))
        rmax = float(run.read(last, "particles", "radius").max())
        # Touching beads: a contact is at most two radii long once the far bead of a contact
        # across the periodic side is taken at its nearest image (LIGGGHTS stores it wrapped,
        # up to a window width away). 1e-9 relative: overlaps are positive, so this is slack.
        seg = np.linalg.norm(p1 - p0, axis=1)
        assert seg[:n_pairs].max() <= 2 * rmax * (1 + 1e-9)
        assert seg[n_pairs:].max() <= rmax * (1 + 1e-9)  # centre to wall contact point
        assert (fn > 0).all()
        # Affine part removed: no net drift left (least squares makes the mean residual vanish
        # to round-off, ~1e-12 of the rms).
        u = rv.displacement(run, taps[-2], taps[-3])
        assert np.linalg.norm(u.mean(axis=0)) < 1e-9 * np.sqrt(np.mean(u ** 2))
        assert "x_lo" not in box.walls and "y_lo" in box.walls  # tiny: periodic in x only
        for scene in sc.SCENES:
            frame, spec = cr.prepare(run, last, cr.RenderOptions(scene, size=(200, 200)))
            _not_blank(scene_render.render_image(frame, spec, (200, 200)))
        files = cr.export_vtk(run, [last], real_run / "vtk")
    import meshio

    beads = meshio.read(real_run / "vtk" / f"beads_{last:06d}.vtu")
    with h5py.File(real_run / "run.h5") as h5:
        assert len(beads.points) == len(h5[f"states/{last:06d}/particles/id"])
    assert len(files) == 6
    page = report.write_report(real_run, size=(200, 200)).read_text()
    assert '<section id="scenes">' in page and "Protocol stages" in page
