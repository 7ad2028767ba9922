"""The output-size estimate against real runs, and the refusal of a run the disk cannot hold."""

from __future__ import annotations

import h5py
import pytest
from taplab.workflow import diskspace, protocol
from taplab.workflow.cli import main
from taplab.workflow.errors import ConfigError

BASE = {"scene": {"cell": {"window_x_diameters": 5.0, "window_y_diameters": 5.0,
                           "fill_height_diameters": 4.0}},
        "stages": [{"kind": "prepare"},
                   {"kind": "gentle", "amplitude_m": 5e-8, "taps": 10, "restart_every": 5,
                    "keep_particles": "none", "keep_contacts": "none"}]}


def _proto(**stage):
    doc = {"scene": BASE["scene"], "stages": [BASE["stages"][0], {**BASE["stages"][1], **stage}]}
    return protocol.from_dict(doc)


def test_kept_states_are_counted_as_the_runner_keeps_them():
    # the runner always keeps each segment's last particle state and the stage's last
    # contact state, whatever the schedules say; the prepared pack is kept whole
    e = diskspace.estimate(_proto())
    assert (e.particle_states, e.contact_states, e.segments, e.taps) == (1 + 2, 1 + 1, 3, 10)
    e = diskspace.estimate(_proto(keep_particles="all", keep_contacts="every:3"))
    assert (e.particle_states, e.contact_states) == (1 + 10, 1 + 4)


def test_estimate_is_linear_in_kept_states():
    # every kept particle state costs the same bytes: the difference between 'all' and
    # 'none' over 10 taps (8 more states) is 8 times one state, exactly
    none, every = diskspace.estimate(_proto()), diskspace.estimate(_proto(keep_particles="all"))
    one = diskspace.PARTICLE_ROW * none.n_particles + 5 * diskspace.DATASET_HEADER
    assert every.states_bytes - none.states_bytes == pytest.approx(8 * one, abs=1)
    kept = diskspace.estimate(_proto(keep_particles="all"), keep_dumps=True)
    assert kept.dump_bytes > every.dump_bytes


@pytest.mark.liggghts
def test_estimate_bounds_the_real_tiny_run(tiny_run):
    """The estimate counts the states the tiny run kept and is not below what it wrote.

    The upper factor 3 covers the bounds the estimate takes on purpose: every relaxation
    check counted in the logs (the tiny preparation stops at 224 of 2032) and 2.5 pairs per
    bead (1.8 measured in this loose pack).
    """
    proto = protocol.read("tiny")
    est = diskspace.estimate(proto)
    with h5py.File(tiny_run / "run.h5", "r") as h5:
        states = [h5["states"][k] for k in h5["states"]]
        n_p = sum("particles" in s for s in states)
        n_c = sum("pairs" in s for s in states)
    assert (est.particle_states, est.contact_states) == (n_p, n_c)
    used = diskspace.directory_bytes(tiny_run)
    assert used <= est.total_bytes <= 3 * used
    # the parsed states alone: within 40% (HDF5 headers and the contact-count bound)
    states_bytes = sum(p.stat().st_size for p in tiny_run.rglob("states.h5"))
    assert states_bytes <= est.states_bytes <= 1.4 * states_bytes


def test_a_run_the_disk_cannot_hold_is_refused_and_a_tight_one_warned(tmp_path, monkeypatch):
    proto = _proto(keep_particles="all")
    need = diskspace.estimate(proto).total_bytes
    with pytest.raises(ConfigError, match="not enough disk space") as err:
        diskspace.check(proto, tmp_path / "r", free_bytes=need // 2)
    assert diskspace.human(need) in str(err.value) and "TAPLAB_DISK_CHECK" in str(err.value)
    warned: list[str] = []
    diskspace.check(proto, tmp_path / "r", free_bytes=int(need * 1.1), warn=warned.append)
    assert len(warned) == 1 and "tight" in warned[0]
    diskspace.check(proto, tmp_path / "r", free_bytes=10 * need, warn=warned.append)
    assert len(warned) == 1
    # what a resumed run already holds is not asked for again
    (tmp_path / "r").mkdir()
    (tmp_path / "r" / "part").write_bytes(b"\0" * (need // 2 + 1))
    diskspace.check(proto, tmp_path / "r", free_bytes=need // 2, warn=warned.append)
    monkeypatch.setenv("TAPLAB_DISK_CHECK", "off")
    diskspace.check(proto, tmp_path / "s", free_bytes=0)


def test_a_set_is_checked_as_a_whole_before_its_first_run(tmp_path):
    """Members side by side share the disk: two that each fit, but not together, are refused
    (the second, against what the first leaves); room for both passes."""
    proto = _proto(keep_particles="all")
    need = diskspace.estimate(proto).total_bytes
    runs = [(tmp_path / "a", proto), (tmp_path / "b", proto)]
    with pytest.raises(ConfigError, match="not enough disk space") as err:
        diskspace.check_set(runs, free_bytes=int(1.5 * need))
    assert str(tmp_path / "b") in str(err.value)
    assert "left after the members before it" in str(err.value)
    diskspace.check_set(runs, free_bytes=int(2.5 * need))
    diskspace.check_set([], free_bytes=0)
    # run one at a time, the dumps of only one member exist at once: the set needs the kept
    # bytes of both and one member's dumps
    est = diskspace.estimate(proto)
    kept = est.total_bytes - est.dump_bytes
    assert est.dump_bytes > 0
    diskspace.check_set(runs, free_bytes=2 * kept + est.dump_bytes, jobs=1)
    with pytest.raises(ConfigError, match="dumps of 1 running beside it"):
        diskspace.check_set(runs, free_bytes=2 * kept + est.dump_bytes, jobs=2)
    with pytest.raises(ConfigError):
        diskspace.check_set(runs, free_bytes=2 * kept + est.dump_bytes - 1, jobs=1)
    # a finished member resumes to nothing and asks for nothing
    from taplab.workflow.derived import DONE
    from taplab.workflow.layout import RunLayout

    for i, st in enumerate(proto.stages):
        sdir = RunLayout(tmp_path / "a").stage_dir(i, st.kind)
        sdir.mkdir(parents=True)
        (sdir / DONE).write_text("")
    diskspace.check_set(runs, free_bytes=int(1.5 * need))


@pytest.mark.liggghts
def test_cli_refuses_a_full_disk_before_liggghts_starts(tmp_path, monkeypatch, capsys):
    # a full file system is simulated by the free space the check reads; LIGGGHTS is real
    class Usage:
        free = 1000

    monkeypatch.setattr(diskspace.shutil, "disk_usage", lambda _p: Usage)
    monkeypatch.setenv("TAPLAB_CACHE", "off")
    out = tmp_path / "r"
    assert main(["run", "tiny", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "not enough disk space" in err and "1.0 kB is free" in err and "Traceback" not in err
    assert not (out / "stages").exists()
