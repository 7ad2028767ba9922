"""Packing fractions against exact answers: phi_surface, phi_bulk and phi_com.

The independent answer is the exact solid volume of a constructed pack inside a box: every
sphere's intersection with the box, integrated slice by slice (the area of a disc cut by a
rectangle is closed-form), summed over the spheres (the packs built here do not overlap, so the
sum is the union). The helper is itself checked on the cases it must get exactly (a whole
sphere, a half, a quarter, an eighth). A 1 % error in any of the three fractions is 0.005-0.006
in phi: each test below states a tolerance well under that.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation
from taplab.workflow.ingest import phi_from_com
from taplab.workflow.packing import (
    Window,
    bulk_box,
    phi_bulk,
    phi_in_box,
    phi_surface,
    surface_height,
)

D = 45e-6
R = D / 2


# ----------------------------------------------------------------------- the exact answer


def _quadrant_area(x: float, y: float, rho: float) -> float:
    """Area of {X <= x, Y <= y} inside the disc X^2 + Y^2 <= rho^2 (centred at the origin)."""
    if rho <= 0 or x <= -rho or y <= -rho:
        return 0.0
    x, y = min(x, rho), min(y, rho)

    def prim(t: float) -> float:  # integral of sqrt(rho^2 - t^2) from 0 to t
        t = max(-rho, min(rho, t))
        return 0.5 * (t * math.sqrt(max(rho * rho - t * t, 0.0)) + rho * rho * math.asin(t / rho))

    def arc(a: float, b: float) -> float:  # integral of the half-chord over [a, min(b, x)]
        b = min(b, x)
        return prim(b) - prim(a) if b > a else 0.0

    def flat(a: float, b: float) -> float:  # length of [a, min(b, x)]
        b = min(b, x)
        return b - a if b > a else 0.0

    c = math.sqrt(max(rho * rho - y * y, 0.0))  # |X| beyond c: the chord lies below y
    if y >= 0:
        return 2 * arc(-rho, -c) + (y * flat(-c, c) + arc(-c, c)) + 2 * arc(c, rho)
    return y * flat(-c, c) + arc(-c, c)


def _disc_in_rectangle(cx, cy, rho, x0, x1, y0, y1) -> float:
    q = _quadrant_area
    return (q(x1 - cx, y1 - cy, rho) - q(x0 - cx, y1 - cy, rho)
            - q(x1 - cx, y0 - cy, rho) + q(x0 - cx, y0 - cy, rho))


def sphere_in_box(c: np.ndarray, r: float, box: np.ndarray) -> float:
    """Exact volume of the sphere (centre c, radius r) inside the box (3, 2)."""
    (x0, x1), (y0, y1), (z0, z1) = box
    za, zb = max(c[2] - r, z0), min(c[2] + r, z1)
    if zb <= za or c[0] + r <= x0 or c[0] - r >= x1 or c[1] + r <= y0 or c[1] - r >= y1:
        return 0.0

    def cap(h):  # volume of a cap of height h
        return math.pi * h * h * (3 * r - h) / 3

    cuts = [(k, b) for k in range(3) for b in box[k] if abs(c[k] - b) < r]
    if len(cuts) <= 1:  # whole, or cut by one plane: closed-form
        if not cuts:
            return 4 / 3 * math.pi * r**3
        k, b = cuts[0]
        small = cap(r - abs(c[k] - b))
        return 4 / 3 * math.pi * r**3 - small if box[k][0] <= c[k] <= box[k][1] else small
    inside = (x0 <= c[0] - r and c[0] + r <= x1 and y0 <= c[1] - r and c[1] + r <= y1)
    if inside:  # only the two z planes cut it: a sphere minus two caps
        return 4 / 3 * math.pi * r**3 - cap(c[2] + r - zb) - cap(za - (c[2] - r))
    # the slice radius crosses an edge or corner distance at these heights: quad's breakpoints
    dists = [abs(c[0] - x0), abs(c[0] - x1), abs(c[1] - y0), abs(c[1] - y1)]
    dists += [math.hypot(a, b) for a in dists[:2] for b in dists[2:]]
    pts = sorted({c[2] + s * math.sqrt(r * r - q * q) for q in dists if q < r for s in (-1, 1)
                  if za < c[2] + s * math.sqrt(r * r - q * q) < zb})

    def area(z):
        return _disc_in_rectangle(c[0], c[1], math.sqrt(max(r * r - (z - c[2]) ** 2, 0.0)),
                                  x0, x1, y0, y1)

    val, _ = integrate.quad(area, za, zb, points=pts or None, epsabs=1e-13 * r**3, epsrel=1e-11,
                            limit=200)
    return val


def exact_fraction(position, radius, box, period_x: float | None = None,
                   period_y: float | None = None) -> float:
    """Exact solid fraction of non-overlapping spheres in ``box``, periodic images included.

    Along a periodic axis the box spans the whole period, so a sphere and its images together
    cross it whole: that axis does not cut it (the images' pieces add up to the sphere).
    """
    cut = np.array(box, float)
    for axis, period in ((0, period_x), (1, period_y)):
        if period is not None:
            assert cut[axis, 1] - cut[axis, 0] == pytest.approx(period, rel=1e-12)
            cut[axis] = [-np.inf, np.inf]
    vol = sum(sphere_in_box(c, r, cut) for c, r in zip(position, radius, strict=True))
    return vol / float(np.prod(np.diff(box, axis=1)))


def test_the_exact_volume_is_exact_on_the_cases_with_a_closed_form():
    c = np.array([0.0, 0.0, 0.0])
    v = 4 / 3 * math.pi
    big = np.array([[-2.0, 2.0], [-2.0, 2.0], [-2.0, 2.0]])
    assert sphere_in_box(c, 1.0, big) == pytest.approx(v, rel=1e-12)
    half = np.array([[0.0, 2.0], [-2.0, 2.0], [-2.0, 2.0]])  # cut by one side plane
    assert sphere_in_box(c, 1.0, half) == pytest.approx(v / 2, rel=1e-10)
    quarter = np.array([[0.0, 2.0], [0.0, 2.0], [-2.0, 2.0]])
    assert sphere_in_box(c, 1.0, quarter) == pytest.approx(v / 4, rel=1e-10)
    eighth = np.array([[0.0, 2.0], [0.0, 2.0], [0.0, 2.0]])
    assert sphere_in_box(c, 1.0, eighth) == pytest.approx(v / 8, rel=1e-10)
    # a cap of height 0.5 cut by a side plane: pi h^2 (3r - h) / 3
    cap = np.array([[0.5, 2.0], [-2.0, 2.0], [-2.0, 2.0]])
    assert sphere_in_box(c, 1.0, cap) == pytest.approx(math.pi * 0.25 * 2.5 / 3, rel=1e-10)
    # a cube inscribed in the sphere lies wholly inside it
    s = 1 / math.sqrt(3)
    cube = np.array([[-s, s], [-s, s], [-s, s]])
    assert sphere_in_box(c, 1.0, cube) == pytest.approx((2 * s) ** 3, rel=1e-10)


# ----------------------------------------------------------------------- constructed packs


def simple_cubic(nx: int, ny: int, nz: int, offset=(0.0, 0.0)) -> np.ndarray:
    """Simple cubic lattice of spacing D, bottom layer on the floor, shifted laterally."""
    g = np.stack(np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"),
                 axis=-1).reshape(-1, 3) * D
    p = g + np.array([R + offset[0], R + offset[1], R])
    p[:, 0] = np.mod(p[:, 0], nx * D)
    p[:, 1] = np.mod(p[:, 1], ny * D)
    return p


def jittered_fcc(rng, lx, ly, height, spacing=1.1 * D, r_spread=0.03, periodic=(True, False)):
    """A dense random pack: an FCC lattice at a random orientation and offset, every bead
    displaced at random and given a random radius, no two beads overlapping and every bead
    inside the walls (and clear of the periodic seams)."""
    a = spacing * math.sqrt(2)  # cubic cell of an FCC lattice with this nearest spacing
    n = math.ceil(2 * max(lx, ly, height) / a) + 2
    base = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]])
    cells = np.stack(np.meshgrid(*(np.arange(-n, n),) * 3, indexing="ij"), -1).reshape(-1, 3)
    pts = ((cells[:, None, :] + base[None]) * a).reshape(-1, 3)
    pts = Rotation.random(random_state=rng).apply(pts) + rng.random(3) * a
    radius = R * (1 + r_spread * rng.uniform(-1, 1, len(pts)))
    room = (spacing - 2 * R * (1 + r_spread)) / 2  # each bead may move this far
    u = rng.normal(size=pts.shape)
    u *= (room * rng.random(len(pts)) ** (1 / 3) / np.linalg.norm(u, axis=1))[:, None]
    pts = pts + 0.999 * u
    lo = np.array([radius, radius, radius]).T
    hi = np.array([lx - radius, ly - radius, height - radius]).T
    keep = np.all((pts >= lo) & (pts <= hi), axis=1)
    return pts[keep], radius[keep]


def random_sequential(rng, lx, ly, height, n_try=4000, r_spread=0.05):
    """Beads tried one by one at random places, each kept if it overlaps no bead kept before
    it (random sequential addition; phi ~ 0.25 for this many tries)."""
    rad = R * (1 + r_spread * rng.uniform(-1, 1, n_try))
    lo = rad[:, None]
    pos = lo + rng.random((n_try, 3)) * (np.array([lx, ly, height]) - 2 * lo)
    pairs = cKDTree(pos).query_pairs(2 * rad.max(), output_type="ndarray")
    dist = np.linalg.norm(pos[pairs[:, 0]] - pos[pairs[:, 1]], axis=1)
    clash = pairs[dist < rad[pairs[:, 0]] + rad[pairs[:, 1]]]
    earlier: list[list[int]] = [[] for _ in range(n_try)]
    for i, j in clash:  # query_pairs lists i < j
        earlier[j].append(i)
    kept = np.zeros(n_try, bool)
    for k in range(n_try):
        kept[k] = not any(kept[i] for i in earlier[k])
    return pos[kept], rad[kept]


def _no_overlap(p, r):
    pairs = cKDTree(p).query_pairs(2.2 * R, output_type="ndarray")
    dist = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)
    return bool(np.all(dist >= (r[pairs[:, 0]] + r[pairs[:, 1]]) * (1 - 1e-12)))  # touching: ok


# ----------------------------------------------------------------------- phi_surface, phi_com


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.3, 0.7), (0.5, 0.5), (0.91, 0.13)])
def test_phi_surface_and_phi_com_of_a_simple_cubic_lattice_are_pi_over_6(offset):
    """A lattice with a flat top: every lateral bin's highest bead top is the top layer's, so
    the envelope is exactly n_z D and phi_surface = pi/6 to round-off (at any lateral
    offset); the centre of mass sits at n_z D / 2, so phi_com = pi/6 too."""
    nx, ny, nz = 8, 6, 7
    p = simple_cubic(nx, ny, nz, (offset[0] * D, offset[1] * D))
    r = np.full(len(p), R)
    w = Window(nx * D, ny * D, True, False)
    assert surface_height(p, r, w) == pytest.approx(nz * D, rel=1e-12)
    assert phi_surface(p, r, w) == pytest.approx(math.pi / 6, rel=1e-12)
    vol = float(np.sum(4 / 3 * math.pi * r**3))
    assert phi_from_com(float(p[:, 2].mean()), vol, w) == pytest.approx(math.pi / 6, rel=1e-12)


def test_phi_surface_of_a_random_pack_under_a_flat_top_layer():
    """A random pack capped by one square layer whose beads sit one per lateral bin: the top
    envelope is the cap's top exactly, so phi_surface = V / (Lx Ly h) with h known."""
    rng = np.random.default_rng(11)
    nx, ny = 8, 6
    lx, ly = nx * D, ny * D
    p, r = jittered_fcc(rng, lx, ly, 6 * D)
    assert _no_overlap(p, r)
    cap = simple_cubic(nx, ny, 1) + np.array([0.0, 0.0, 6 * D])  # one bead per D-wide bin
    p = np.vstack([p, cap])
    r = np.concatenate([r, np.full(len(cap), R)])
    assert round(lx / (2 * r.mean())) == nx  # the bins are D wide, one cap bead in each
    w = Window(lx, ly, True, False)
    p_cap_top = 6 * D + 2 * R
    assert surface_height(p, r, w) == pytest.approx(p_cap_top, rel=1e-12)
    vol = float(np.sum(4 / 3 * math.pi * r**3))
    assert phi_surface(p, r, w) == pytest.approx(vol / (lx * ly * p_cap_top), rel=1e-12)


def test_phi_com_of_a_layered_fcc_pile_is_its_flat_top_fraction():
    """FCC (100) layers stacked on the floor, n layers a/2 apart: the centre of mass is at
    R + (n - 1) a / 4 and the pile's top at 2 R + (n - 1) a / 2, twice that: phi_com equals
    V / (A h_top) exactly, and tends to the lattice's pi / (3 sqrt 2) = 0.7405 for many layers.
    The centre of mass is mass-weighted, as LIGGGHTS' xcm is (one bead density)."""
    a = math.sqrt(2) * D
    m = 6  # cells per side: the layer is periodic in x and y
    layers = []
    for k in range(9):
        ij = np.stack(np.meshgrid(np.arange(m), np.arange(m), indexing="ij"), -1).reshape(-1, 2)
        half = [[0.0, 0.0], [0.5, 0.5]] if k % 2 == 0 else [[0.5, 0.0], [0.0, 0.5]]
        xy = np.vstack([ij + half[0], ij + half[1]]) * a
        layers.append(np.column_stack([np.mod(xy[:, 0], m * a), np.mod(xy[:, 1], m * a),
                                       np.full(len(xy), R + k * a / 2)]))
    p = np.vstack(layers)
    r = np.full(len(p), R)
    lx = ly = m * a
    w = Window(lx, ly, True, True)
    vol = float(np.sum(4 / 3 * math.pi * r**3))
    h_top = 2 * R + 8 * a / 2
    mass = r**3
    zcm = float(np.sum(mass * p[:, 2]) / mass.sum())
    assert phi_from_com(zcm, vol, w) == pytest.approx(vol / (lx * ly * h_top), rel=1e-12)
    # nine layers a/2 apart hold the lattice's fraction over a thickness 9 a / 2
    assert vol / (lx * ly * h_top) == pytest.approx(
        math.pi / (3 * math.sqrt(2)) * 4.5 * a / h_top, rel=1e-12)
    assert _no_overlap(p, r)
    assert phi_from_com(-1e-9, vol, w) != phi_from_com(-1e-9, vol, w)  # below the floor: NaN


# ----------------------------------------------------------------------- phi_bulk

#: |phi_bulk - exact| / exact allowed: half the 1 % the numbers must be good to. The jittered
#: sampling's standard deviation is at most 0.013 / sqrt(N) (packing's docstring): on the
#: boxes below (N >= 250 beads) that is <= 8e-4, i.e. the tolerance is >= 3.5 of them at
#: phi = 0.55 (the loose packs, phi ~ 0.25, hold fewer beads but spread less: 0.005 / sqrt(N)).
PHI_BULK_REL_TOL = 0.005


def test_bulk_box_keeps_its_margins_from_walls_floor_and_surface():
    p = simple_cubic(10, 8, 9)
    r = np.full(len(p), R)
    box = bulk_box(p, r, Window(10 * D, 8 * D, False, False))
    assert box == pytest.approx(np.array([[2 * D, 8 * D], [2 * D, 6 * D], [2 * D, 7 * D]]),
                                rel=1e-12)
    box = bulk_box(p, r, Window(10 * D, 8 * D, True, False), margin=1.5)
    assert box == pytest.approx(np.array([[0, 10 * D], [1.5 * D, 6.5 * D],
                                          [1.5 * D, 7.5 * D]]), rel=1e-12, abs=1e-18)
    assert bulk_box(simple_cubic(10, 8, 3), np.full(240, R), Window(10 * D, 8 * D)) is None
    assert math.isnan(phi_bulk(simple_cubic(10, 8, 3), np.full(240, R), Window(10 * D, 8 * D)))


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.1, 0.3, 0.0), (0.25, 0.25, 0.4),
                                    (0.5, 0.5, 0.5)])
def test_phi_bulk_of_a_lattice_aligned_with_the_sampling_grid(offset):
    """The case a regular sampling grid got wrong (0.547 at no offset for pi/6 = 0.5236):
    a simple cubic lattice of spacing D against 8 points per diameter. The box holds whole
    lattice cells along x and y (periodic) and the exact answer is computed for it, layer
    cuts in z included."""
    nx, ny, nz = 8, 8, 10
    p = simple_cubic(nx, ny, nz, (offset[0] * D, offset[1] * D))
    p[:, 2] += offset[2] * D  # the floor gap moves the layers against the box's z planes
    r = np.full(len(p), R)
    w = Window(nx * D, ny * D, True, True)
    box = bulk_box(p, r, w)
    exact = exact_fraction(p, r, box, nx * D, ny * D)
    if offset[2] == 0:
        assert exact == pytest.approx(math.pi / 6, rel=1e-9)  # whole layers in the box
    assert abs(phi_bulk(p, r, w) - exact) < PHI_BULK_REL_TOL * exact


@pytest.mark.parametrize("seed", [1, 2])
def test_phi_bulk_of_random_packs_against_their_exact_solid_fraction(seed):
    """Dense (jittered FCC at a random orientation, phi ~ 0.5) and loose (random sequential
    addition, phi ~ 0.25) polydisperse packs, periodic across the width (walls along y on the
    dense one: its box is cut by the margin planes, so the exact volume integrates those cuts)."""
    rng = np.random.default_rng(seed)
    lx, ly, height = 10 * D, 10 * D, 16 * D
    cases = [(jittered_fcc(rng, lx, ly, height), False),
             (jittered_fcc(rng, lx, ly, height), True),
             (random_sequential(rng, lx, ly, height, n_try=6000), True)]
    for (p, r), periodic_y in cases:
        assert _no_overlap(p, r)
        w = Window(lx, ly, True, periodic_y)
        box = bulk_box(p, r, w)
        exact = exact_fraction(p, r, box, lx, ly if periodic_y else None)
        assert 0.2 < exact < 0.7
        assert abs(phi_bulk(p, r, w) - exact) < PHI_BULK_REL_TOL * exact, (periodic_y, exact)


def test_phi_bulk_sampling_error_is_what_the_docstring_states():
    """Over sampling seeds on one pack, the mean is the exact fraction (unbiased) and the
    spread is below 0.013 / sqrt(N). 25 seeds: the mean is known to spread / 5, so it lies
    within 4 of those."""
    rng = np.random.default_rng(5)
    lx, ly, height = 10 * D, 8 * D, 9 * D
    p, r = jittered_fcc(rng, lx, ly, height)
    w = Window(lx, ly, True, True)
    box = bulk_box(p, r, w)
    exact = exact_fraction(p, r, box, lx, ly)
    vals = np.array([phi_bulk(p, r, w, seed=s) for s in range(25)])
    n_in_box = exact * np.prod(np.diff(box, axis=1)) / (4 / 3 * math.pi * np.mean(r**3))
    stated = 0.013 / math.sqrt(n_in_box)
    assert vals.std(ddof=1) < stated
    assert abs(vals.mean() - exact) < 4 * vals.std(ddof=1) / math.sqrt(25)
    assert phi_bulk(p, r, w) == phi_bulk(p, r, w)  # a state's own number is reproducible


def test_phi_bulk_at_a_finer_sampling_is_exact_to_a_tenth_of_a_percent():
    """Jittered sampling converges fast: at 16 points per diameter the dense packs of seeds
    1-5 were within 2.8e-4 of their exact fraction (measured), so 1e-3 is 3.5 of the worst
    and a bias of 0.15 % anywhere in phi_bulk is caught (the default 8 points leave 0.5 %)."""
    for seed in (1, 3, 5):
        rng = np.random.default_rng(seed)
        lx, ly, height = 10 * D, 10 * D, 16 * D
        p, r = jittered_fcc(rng, lx, ly, height)
        w = Window(lx, ly, True, True)
        exact = exact_fraction(p, r, bulk_box(p, r, w), lx, ly)
        assert phi_bulk(p, r, w, points_per_diameter=16) == pytest.approx(exact, rel=1e-3)


def test_phi_in_box_on_a_given_box_and_the_difference_of_two_states_in_it():
    """A box the caller fixes (off-centre, walled on every side) reads the pack's exact fraction,
    and the same box and seed on two states resolve one bead's volume: removing the bead
    nearest the centre lowers phi by V_bead / V_box (~2e-3 here) to 10 % on each of 3 seeds
    (measured: within 3.5 % on 5), where two independent estimates would each be off by ~6e-4."""
    rng = np.random.default_rng(3)
    lx, ly, height = 10 * D, 10 * D, 16 * D
    p, r = jittered_fcc(rng, lx, ly, height)
    w = Window(lx, ly, False, False)
    box = np.array([[1 * D, 7 * D], [2 * D, 8 * D], [3 * D, 9 * D]])
    exact = exact_fraction(p, r, box)
    assert abs(phi_in_box(p, r, w, box) - exact) < PHI_BULK_REL_TOL * exact
    k = int(np.argmin(((p - box.mean(axis=1)) ** 2).sum(axis=1)))
    keep = np.arange(len(p)) != k
    one_bead = 4 / 3 * math.pi * r[k] ** 3 / float(np.prod(np.diff(box, axis=1)))
    for seed in range(3):
        drop = phi_in_box(p, r, w, box, seed=seed) - phi_in_box(p[keep], r[keep], w, box,
                                                                 seed=seed)
        assert drop == pytest.approx(one_bead, rel=0.10)
