"""benchmarks/bond_order.py, the crystallisation check of docs/results.md, on known structures."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bond_order import bond_order  # benchmarks/ is a directory of scripts, not a package


def test_fcc_is_crystal_with_its_q6_and_a_gas_is_not():
    a = np.sqrt(2.0)  # fcc of unit nearest-neighbour distance, 6 x 6 x 6 cells
    basis = np.array([[0, 0, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [0, 0.5, 0.5]]) * a
    cells = np.array([[i, j, k] for i in range(6) for j in range(6) for k in range(6)]) * a
    pts = (cells[:, None, :] + basis[None, :, :]).reshape(-1, 3)
    q6, crystal = bond_order(pts, 1.0, 6 * a)  # periodic along x, walls along y and z
    inner = np.all((pts[:, 1:] > 1.5) & (pts[:, 1:] < 6 * a - 2.0), axis=1)
    # fcc's q6 is 0.57452 (Steinhardt et al. 1983): exact for 12 neighbours at equal distance
    assert np.allclose(q6[inner], 0.574524, atol=1e-5)
    assert crystal[inner].all()
    gas = np.random.default_rng(1).uniform(0.0, 8.0, (400, 3))
    assert not bond_order(gas, 1.0, 8.0)[1].any()
