"""Two MPI ranks for real: bit-identical results per rank count, and 1 against 2 ranks.

A pack of 4 x 4 x 3 diameters (~50 beads) is prepared once on 1 rank (2 ranks on a shared
2-core machine spend minutes in a preparation), then tapped 3 times (1-cycle Hann taps) three
times from it: twice on 2 ranks and once on 1. The stage cache's key does not hold the rank
count, so each run gets a cache of its own that holds only the prepared pack.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from taplab.workflow import protocol, stagecache
from taplab.workflow.runner import Runner, RunOptions

pytestmark = pytest.mark.liggghts

DOC = {"scene": {"cell": {"window_x_diameters": 4.0, "window_y_diameters": 4.0,
                          "fill_height_diameters": 3.0},
                 "vibration": {"cycles": 1, "envelope": "hann"},
                 "relaxation": {"quiet_ratio": 1e-8, "max_s": 4e-3}},
       # insert/pack on two ranks misses a few beads at phi 0.3 in so small a box
       "stages": [{"kind": "prepare"},
                  {"kind": "gentle", "taps": 3, "keep_particles": "all",
                   "keep_contacts": "all"}]}

#: Per-tap numbers that are the simulation's (timings and the like are not).
PHYSICS = ("steps", "kinetic_energy_J", "wall_load_N", "cell_z_m", "phi_surface", "phi_bulk",
           "phi_com")


def _states(root):
    """Every dataset of every kept state, by name."""
    out = {}
    with h5py.File(root / "run.h5") as h5:
        for key in h5["states"]:  # external links into the segments: resolved one by one
            def visit(name, obj, key=key):
                if isinstance(obj, h5py.Dataset):
                    out[f"{key}/{name}"] = obj[()]
            h5["states"][key].visititems(visit)
        taps = {k: h5["taps"][k][()] for k in PHYSICS if k in h5["taps"]}
    return out, taps


@pytest.fixture(scope="module")
def runs(tmp_path_factory, liggghts_bin):
    proto = protocol.from_dict(DOC)
    prep = protocol.from_dict({**DOC, "stages": DOC["stages"][:1]})
    assert prep.stage_hash(0) == proto.stage_hash(0)
    base = tmp_path_factory.mktemp("mpi")
    mp = pytest.MonkeyPatch()
    out = {}
    try:
        mp.setenv("TAPLAB_CACHE", "off")
        Runner(prep, base / "prepared", RunOptions(np=1, progress=False)).run()
        for name, ranks in (("np2-a", 2), ("np2-b", 2), ("np1", 1)):
            cache = base / f"cache-{name}"
            stagecache.store(cache, proto.stage_hash(0), base / "prepared" / "stages"
                             / "00-prepare")
            mp.setenv("TAPLAB_CACHE", str(cache))
            out[name] = Runner(proto, base / name, RunOptions(np=ranks, progress=False)).run()
    finally:
        mp.undo()
    return base, out["np2-a"], out["np2-b"], out["np1"]


def test_two_runs_on_two_ranks_are_bit_identical(runs):
    """The README's promise: for a given rank count, every number a run stores repeats to
    the last bit (positions, velocities, contact forces and springs of every kept state, and
    the per-tap records), from the same prepared pack."""
    base, a, b, _ = runs
    assert a["np"] == b["np"] == 2
    sa, ta = _states(base / "np2-a")
    sb, tb = _states(base / "np2-b")
    assert sa.keys() == sb.keys() and len(sa) > 20
    for name in sa:
        assert np.array_equal(sa[name], sb[name], equal_nan=True), name
    for key in ta:
        assert np.array_equal(ta[key], tb[key], equal_nan=True), key


def test_one_rank_differs_from_two_only_by_round_off_grown_over_three_taps(runs):
    """From the same prepared pack, 1 and 2 ranks sum forces in another order: the packs
    part by round-off, which three gentle taps amplify but do not make macroscopic. Seen: the
    positions differ by at most 2e-12 diameters (the last bits of a position), the kinetic
    energy at rest by 1e-8 of itself. Allowed: 1e-9 diameters (a gentle tap moves beads by
    ~1e-4 d, a rearrangement by 1e-2 d), the same contacts, the same relaxation steps, and the
    packing fractions and wall load to 1e-9 of themselves (1 % of phi is 6e-3)."""
    base, a, _, c = runs
    assert a["np"] == 2 and c["np"] == 1
    s2, t2 = _states(base / "np2-a")
    s1, t1 = _states(base / "np1")
    assert s1.keys() == s2.keys()
    d = 2 * float(np.mean(s2["000000/particles/radius"]))
    assert np.array_equal(s1["000000/particles/position"], s2["000000/particles/position"])
    for name in s2:
        if name.endswith("particles/position"):
            assert np.max(np.abs(s1[name] - s2[name])) < 1e-9 * d, name
        if name.endswith("pairs/id_i"):  # the same contacts (listed in another order)
            pj = name[:-1] + "j"

            def keys(s, pj=pj, name=name):
                lo, hi = np.minimum(s[name], s[pj]), np.maximum(s[name], s[pj])
                return np.sort(lo * (1 << 32) + hi)

            assert np.array_equal(keys(s1), keys(s2)), name
    assert np.array_equal(t1["steps"], t2["steps"])
    for key in ("phi_surface", "phi_bulk", "phi_com", "wall_load_N"):
        assert np.allclose(t1[key], t2[key], rtol=1e-9, atol=0, equal_nan=True), key
