"""Blow-up detection during taps: an oversized step is stopped with the knob named, the
kinetic-energy check stops a tap above its limit, and a kept contact state whose overlaps
exceed the limit stops the run.

The lost-atoms path (an oversized step in the preparation) is tested in test_failures.py.
Here the pack is prepared at a safe step and the *tap* stage runs with the oversized one, so
the failure happens where a user's scaled protocol would meet it.
"""

from __future__ import annotations

import dataclasses
import shutil

import pytest
from taplab.workflow import protocol, stagecache
from taplab.workflow.errors import SimulationError
from taplab.workflow.ingest import ingest_segment
from taplab.workflow.runner import Runner, RunOptions

pytestmark = pytest.mark.liggghts

# 50 kHz makes a vibration period ~6 steps at 2-3 Rayleigh times, and a 20 µs relaxation
# check interval ~5 steps: the kinetic energy is tested often enough to catch the exponential
# growth before beads leave the box (at 1 kHz the first check comes after ~300 steps, when
# LIGGGHTS has already lost atoms: that path is test_failures.py's).
FREQ = 50e3


def _doc(dt_fraction: float, force: bool) -> dict:
    return {"scene": {
        # free surface: the overburden's traction on the top layer makes the blow-up lose
        # beads through the top before the kinetic-energy check sees it
        "cell": {"window_x_diameters": 5.0, "window_y_diameters": 5.0,
                 "fill_height_diameters": 4.0, "lid_pressure_pa": 0.0},
        "vibration": {"cycles": 20, "frequency_hz": FREQ},
        "relaxation": {"max_s": 1e-3, "check_interval_s": 2e-5},
        "numerics": {"dt_fraction": dt_fraction, "force_dt": force}},
        # strong-tap peak acceleration of the 1 kHz protocols (a = A w^2 kept)
        "stages": [{"kind": "prepare"},
                   {"kind": "compact", "amplitude_m": 3e-7 * (1e3 / FREQ) ** 2, "taps": 2,
                    "keep_contacts": "all"}]}


@pytest.fixture(scope="module")
def safe_pack(tmp_path_factory):
    """(cache, safe protocol, prepared stage dir): the pack prepared at 0.15 t_R."""
    root = tmp_path_factory.mktemp("stability")
    cache = root / "cache"
    safe = protocol.from_dict(_doc(0.15, False))
    mp = pytest.MonkeyPatch()
    mp.setenv("TAPLAB_CACHE", str(cache))
    try:
        Runner(dataclasses.replace(safe, stages=safe.stages[:1]), root / "prep",
               RunOptions(progress=False)).run()
    finally:
        mp.undo()
    return cache, safe, root / "prep" / "stages" / "00-prepare"


def _with_pack(cache, prepared, proto) -> None:
    """File the safe preparation under ``proto``'s preparation key (the step enters the key)."""
    stagecache.store(cache, proto.stage_hash(0), prepared)


def test_oversized_step_in_taps_is_stopped_and_names_the_knob(safe_pack, tmp_path,
                                                               monkeypatch):
    """~2.85 Rayleigh times: the pack blows up within the stage, whichever check sees it first.

    The kinetic energy grows ~10x per step once the instability sets in, so whether the
    check at a cycle's end (every 6 steps here) or LIGGGHTS' lost-atoms error comes first
    depends on round-off (seen both ways); either error names the stage and dt_fraction.
    """
    cache, _safe, prepared = safe_pack
    monkeypatch.setenv("TAPLAB_CACHE", str(cache))
    # 3 x 0.95 (the step is shortened to whole steps per period): ~2.85 Rayleigh times, far
    # beyond the explicit integrator's limit; the run is refused unless force_dt is set
    bad = protocol.from_dict(_doc(3.0, True))
    assert bad.scene.derived()["dt_over_rayleigh"] > 2.0
    _with_pack(cache, prepared, bad)
    with pytest.raises(SimulationError) as err:
        Runner(bad, tmp_path / "bad", RunOptions(progress=False)).run()
    text = str(err.value)
    assert "01-compact" in text and "dt_fraction" in text
    assert "BLOWUP kinetic energy" in text or "beads left the box" in text
    if "BLOWUP kinetic energy" in text:
        ke, limit = _ke_and_limit(text)
        assert ke > limit


def test_kinetic_energy_above_the_limit_stops_the_tap(safe_pack, tmp_path, monkeypatch):
    """The check itself, made deterministic: with the blow-up unit set 1e12 below a healthy
    tap's kinetic energy (~1e-16 J) the first check of tap 1 trips, and the error quotes the
    stage, the tap, the measured energy and the limit."""
    from taplab.workflow import deck

    _cache, safe, prepared = safe_pack
    # a cache of its own holding only the preparation: no finished tap stage to reuse
    cache = tmp_path / "cache"
    monkeypatch.setenv("TAPLAB_CACHE", str(cache))
    _with_pack(cache, prepared, safe)
    monkeypatch.setattr(deck, "kinetic_scale", lambda proto, i: 1e-30)
    with pytest.raises(SimulationError) as err:
        Runner(safe, tmp_path / "low", RunOptions(progress=False)).run()
    text = str(err.value)
    assert "BLOWUP kinetic energy" in text and "dt_fraction" in text
    assert "01-compact" in text and "tap 1" in text
    ke, limit = _ke_and_limit(text)
    # the limit is the patched unit times the blow-up ratio times the beads
    n = safe.scene.relaxation.blowup_ratio * 1e-30
    assert limit == pytest.approx(n * _beads(text), rel=1e-6) and ke > 1e6 * limit


def _beads(text: str) -> int:
    """The bead count of the thermo lines the error quotes (the 'Atoms' column)."""
    import re

    rows = re.findall(r"^\s*\d+\s+(\d+)\s+\S+\s+\S+\s+\S+\s*$", text, flags=re.M)
    return int(rows[-1])


def _ke_and_limit(text: str) -> tuple[float, float]:
    after = text.split("BLOWUP kinetic energy ", 1)[1]
    ke, rest = after.split(" J above ", 1)
    return float(ke), float(rest.split(" J", 1)[0])


def test_safe_step_keeps_hertz_overlaps_and_the_overlap_limit_stops_the_run(safe_pack,
                                                                              tmp_path,
                                                                              monkeypatch):
    cache, safe, _prepared = safe_pack
    monkeypatch.setenv("TAPLAB_CACHE", str(cache))
    root = tmp_path / "ok"
    summary = Runner(safe, root, RunOptions(progress=False, keep_dumps=True)).run()
    assert summary["status"] == "complete"
    seg = root / "stages" / "01-compact" / "seg0000"
    shutil.copytree(seg, tmp_path / "seg")
    facts = ingest_segment(tmp_path / "seg", _window(safe), "compact", summary["timestep_s"],
                           keep_dumps=True)
    worst = max(f["max_overlap_ratio"] for f in facts.values() if "max_overlap_ratio" in f)
    # Hertz, delta = (9 F^2 / (16 R* E*^2))^(1/3), at E = 10 MPa under a few bead weights
    # (F ~ 5 m g' ~ 3.5e-9 N, R* = d/4) gives delta / r ~ 1.2e-4 (measured 2.2e-4): a decade
    # either way allows for the load spread of a 4 d pile and stays far below the 5% limit,
    # which only a blown-up or far too soft pack reaches
    assert 3e-5 < worst < 3e-3
    # the same rest states with a limit below their largest overlap: the run is stopped,
    # naming the stage, the tap and the measured ratio
    with pytest.raises(SimulationError, match=r"largest bead overlap is .* of a radius") as err:
        ingest_segment(tmp_path / "seg", _window(safe), "compact", summary["timestep_s"],
                       max_overlap_ratio=0.5 * worst, keep_dumps=True)
    assert "compact" in str(err.value)


def _window(proto):
    from taplab.workflow.packing import Window

    scene = proto.scene
    lx, ly = scene.cell.window(scene.beads)
    return Window(lx, ly, scene.cell.periodic_x, scene.cell.periodic_y)
