"""Is a pack crystallising? Steinhardt's q6 and the crystal-like fraction of its kept states.

    .venv/bin/python benchmarks/bond_order.py RUN [--every K]

For each kept state of RUN (every K-th one, default 10, and the last of every stage): the
mean local q6 over the beads and the fraction of crystal-like beads by the criterion of ten
Wolde, Ruiz-Montero and Frenkel (J. Chem. Phys. 104, 9932, 1996): two neighbours (centres
closer than 1.4 mean diameters, the first minimum of g(r) in a dense pack) are bonded when the
normalised product of their q6m vectors exceeds 0.7, and a bead with 7 or more such bonds is
crystal-like. Periodic along x (minimum image), walls elsewhere: beads at the walls have fewer
neighbours and count as crystal-like only through the bonds they have. Checks: a perfect fcc
lattice gives q6 = 0.575 and a fraction of 1, a random gas a fraction of 0. Nothing is run.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import sph_harm_y
from taplab.analysis.pipeline.readers import sorted_state
from taplab.workflow.rundata import RunData

L = 6
CUTOFF_DIAMETERS = 1.4
BOND_PRODUCT = 0.7
CRYSTAL_BONDS = 7


def bond_order(pos: np.ndarray, diameter: float, period_x: float | None
               ) -> tuple[np.ndarray, np.ndarray]:
    """(q6 per bead, crystal-like mask) of positions ``pos`` (m), periodic along x if given."""
    p = pos - pos.min(axis=0)
    box = None
    if period_x:
        p[:, 0] %= period_x
        big = 10 * (np.ptp(p, axis=0).max() + diameter)  # no wrap along y and z
        box = [period_x, big, big]
    pairs = cKDTree(p, boxsize=box).query_pairs(CUTOFF_DIAMETERS * diameter,
                                                output_type="ndarray")
    v = p[pairs[:, 1]] - p[pairs[:, 0]]
    if period_x:
        v[:, 0] -= period_x * np.round(v[:, 0] / period_x)
    r = np.linalg.norm(v, axis=1)
    theta, phi = np.arccos(np.clip(v[:, 2] / r, -1, 1)), np.arctan2(v[:, 1], v[:, 0])
    m = np.arange(-L, L + 1)
    y = sph_harm_y(L, m[None, :], theta[:, None], phi[:, None])
    n = len(p)
    q = np.zeros((n, 2 * L + 1), complex)
    count = np.zeros(n)
    for end in (0, 1):  # Y_lm(-v) = Y_lm(v) for even l: both ends add the same
        np.add.at(q, pairs[:, end], y)
        np.add.at(count, pairs[:, end], 1)
    q /= np.maximum(count, 1)[:, None]
    norm = np.linalg.norm(q, axis=1)
    q6 = np.sqrt(4 * np.pi / (2 * L + 1)) * norm
    unit = q / np.maximum(norm, 1e-300)[:, None]
    bonded = np.real(np.sum(unit[pairs[:, 0]] * np.conj(unit[pairs[:, 1]]), axis=1)) > BOND_PRODUCT
    bonds = np.zeros(n)
    for end in (0, 1):
        np.add.at(bonds, pairs[bonded, end], 1)
    return q6, bonds >= CRYSTAL_BONDS


def main(argv: list[str]) -> int:
    if not argv:
        print(__doc__)
        return 2
    run, every = Path(argv[0]), int(argv[argv.index("--every") + 1]) if "--every" in argv else 10
    with RunData(run) as data:
        d = float(data.params["scene"]["beads"]["diameter_m"])
        period = data.window_size()[0] if data.periodic()[0] else None
        stage = dict(zip(np.asarray(data.taps["index"]).astype(int),
                         np.asarray(data.taps["stage"]).astype(str), strict=True))
        kept = data.kept_taps()
        last_of_stage = {t for t, nxt in zip(kept, [*kept[1:], None], strict=True)
                         if nxt is None or stage.get(nxt) != stage.get(t)}
        print(f"{run}: tap, stage, mean q6, crystal-like fraction")
        for i, tap in enumerate(kept):
            if i % every and tap not in last_of_stage:
                continue
            _, pos = sorted_state(data, tap)
            q6, crystal = bond_order(pos, d, period)
            print(f"{tap:6d} {stage.get(tap, 'prepare'):8s} {q6.mean():.3f} {crystal.mean():.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
