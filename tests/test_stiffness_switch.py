"""A stage at its own Young's modulus: hard_particles above 1 GPa, a re-settle, Hertz overlaps.

A pack settled at 10 MPa is not at rest at a stiffer modulus: its overlaps are
(E_soft / E_stiff)^(2/3) too large. The stage re-settles it before its first tap; after that
the contact forces carry the same load (weight and overburden), so every overlap shrinks by
the Hertz factor. Measured here on a small pack at 2 GPa (cheap: the step is 14x the 63 GPa
one), which already needs LIGGGHTS' ``hard_particles yes``.
"""

from __future__ import annotations

import h5py
import numpy as np
import pytest
from taplab.workflow import deck, protocol
from taplab.workflow.runner import Runner, RunOptions

pytestmark = pytest.mark.liggghts

SOFT, STIFF = 1e7, 2e9


def _doc() -> dict:
    return {"scene": {"cell": {"window_x_diameters": 4.0, "window_y_diameters": 4.0,
                               "fill_height_diameters": 3.0},
                      "vibration": {"cycles": 1, "envelope": "hann"},
                      "relaxation": {"quiet_ratio": 1e-8, "max_s": 1e-3}},
            "stages": [{"kind": "prepare"},
                       {"kind": "null", "taps": 1, "youngs_modulus_pa": STIFF,
                        "settle_max_s": 3e-3}]}


def test_stiff_stage_deck_declares_hard_particles_and_resettles_once():
    proto = protocol.from_dict(_doc())
    first = deck.render_taps(proto, 1, 1, 1, "../x/end.restart", [], [])
    assert "hard_particles  yes" in first and "relax_resettle" in first
    assert f"peratomtype {STIFF:.15g}" in first.replace("2000000000", f"{STIFF:.15g}")
    later = deck.render_taps(proto, 1, 2, 2, "../x/end.restart", [], [], first_segment=False)
    assert "relax_resettle" not in later
    # the step follows the stage's modulus: t_R ~ E^(-1/2)
    soft_dt = proto.scene.timestep()[0]
    stiff_dt = proto.scene.timestep(STIFF)[0]
    assert stiff_dt / soft_dt == pytest.approx((SOFT / STIFF) ** 0.5, rel=0.02)
    assert proto.as_dict()["stages"][1]["timestep_s"] == stiff_dt


def test_overlaps_shrink_by_the_hertz_factor_after_the_switch(tmp_path, monkeypatch):
    """Stiffer contacts: each overlap shrinks as (F_stiff / F_soft)^(2/3) (E_soft / E_stiff)^(2/3).

    Hertz: delta = (3 F / (4 E* sqrt(R*)))^(2/3). Matched contact by contact (the ones present
    in both states), the overlap ratio over the Hertz factor of that contact's force ratio is
    one; its median over ~100 contacts must be within 5 % (the re-settle's residual motion and
    the dump's 9 digits; a linear spring would be off by a factor 6, no re-settle by 35).
    """
    monkeypatch.setenv("TAPLAB_CACHE", "off")
    proto = protocol.from_dict(_doc())
    s = Runner(proto, tmp_path / "r", RunOptions(progress=False)).run()
    assert s["status"] == "complete"
    log = (tmp_path / "r" / "stages" / "01-null" / "seg0000" / "log.liggghts").read_text()
    assert "TAPLAB resettled" in log
    # the stage entry says how the re-settle ended, by the taps' own test
    resettle = s["stages"][1]["resettle"]
    assert resettle["checks"] >= 1
    assert resettle["quiet"] is (resettle["kinetic_energy_J"] < proto.scene.quiet_energy())
    assert "resettle" not in s["stages"][0]  # the preparation settles, it never re-settles
    with h5py.File(tmp_path / "r" / "run.h5") as h5:
        soft, stiff = (_contacts(h5[f"states/{t:06d}/pairs"]) for t in (0, 1))
    common = sorted(set(soft) & set(stiff))
    assert len(common) > 0.5 * len(soft)
    ratio = np.array([stiff[k][0] / soft[k][0] for k in common])
    force = np.array([stiff[k][1] / soft[k][1] for k in common])
    hertz = (SOFT / STIFF) ** (2 / 3) * force ** (2 / 3)
    assert np.median(ratio / hertz) == pytest.approx(1.0, rel=0.05), np.median(ratio)
    # the walls still carry the weight and the overburden at rest
    assert s["taps"][0]["wall_load_N"] == pytest.approx(s["initial"]["wall_load_N"], rel=1e-3)


def _contacts(group) -> dict[tuple[int, int], tuple[float, float]]:
    """{(id_i, id_j): (overlap, |F_n|)} of one state's pair contacts."""
    i, j = group["id_i"][()], group["id_j"][()]
    fn = np.linalg.norm(group["force_normal"][()], axis=1)
    return {(min(a, b), max(a, b)): (d, f)
            for a, b, d, f in zip(i.tolist(), j.tolist(), group["overlap"][()].tolist(),
                                  fn.tolist(), strict=True)}
