"""The tap's drive: an enveloped sine series that starts and ends at rest, read from the deck.

Tolerances: the phases are sums of a few sines evaluated in double precision, so "zero" means
round-off of the largest term, 1e-12 of the amplitude (or of A w, A w^2) here.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest
from taplab.workflow import deck, drive, protocol
from taplab.workflow.scene import G0, Vibration

A = 50e-9
F = 1000.0
W = 2 * math.pi * F


def _ends_and_joints(vib: Vibration, amp: float = A) -> list[tuple[str, np.ndarray]]:
    """(label, (z, v, a)) at the start and end of every phase."""
    out = []
    for i, ph in enumerate(vib.phases(amp)):
        t_end = ph.cycles / vib.frequency_hz
        out.append((f"phase {i} start", np.array(ph.kinematics(np.array([0.0])))[:, 0]))
        out.append((f"phase {i} end", np.array(ph.kinematics(np.array([t_end])))[:, 0]))
    return out


@pytest.mark.parametrize("envelope", ["hann", "ramps"])
@pytest.mark.parametrize("waveform,harmonics", [("sine", 1), ("square", 1), ("square", 3)])
@pytest.mark.parametrize("cycles", [2, 4, 10])
def test_smooth_taps_start_and_end_at_rest(envelope, waveform, harmonics, cycles):
    vib = Vibration(waveform=waveform, harmonics=harmonics, cycles=cycles, envelope=envelope)
    scale = np.array([A, A * W * 2 * harmonics, A * (W * 2 * harmonics) ** 2])
    pts = _ends_and_joints(vib)
    # both ends of the tap: displacement, velocity and acceleration vanish
    for _, zva in (pts[0], pts[-1]):
        assert np.all(np.abs(zva) < 1e-12 * scale)
    # at every joint between phases the cell is at its rest position and z, v, a are
    # continuous (the ramps meet the plateau at its phase 0)
    for (_, before), (_, after) in zip(pts[1:-1:2], pts[2:-1:2], strict=True):
        assert abs(before[0]) < 1e-12 * A and abs(after[0]) < 1e-12 * A
        assert np.all(np.abs(before - after) < 1e-12 * scale)


def test_the_unwindowed_drive_kicks_the_cell_at_both_ends():
    vib = Vibration(waveform="square", harmonics=1, cycles=4, envelope="none")
    (_, start), *_, (_, end) = _ends_and_joints(vib)
    # a bare series starts at full speed 4 A w / pi (0.4 mm/s at 50 nm, 1 kHz)
    assert start[1] == pytest.approx(4 * A * W / math.pi, rel=1e-12)
    assert end[1] == pytest.approx(4 * A * W / math.pi, rel=1e-9)


def test_hann_is_the_carrier_times_sin_squared():
    vib = Vibration(waveform="sine", cycles=4, envelope="hann")
    t = np.linspace(0, 4e-3, 1001)
    z = vib.kinematics(A, t)[0]
    want = A * np.sin(W * t) * np.sin(math.pi * t / 4e-3) ** 2
    assert np.max(np.abs(z - want)) < 1e-12 * A


def test_ramps_are_raised_cosines_around_the_carrier():
    vib = Vibration(waveform="sine", cycles=6, envelope="ramps", ramp_cycles=2)
    t = np.linspace(0, 6e-3, 3001, endpoint=False)
    z = vib.kinematics(A, t)[0]
    k = 2e-3
    env = np.where(t < k, 0.5 * (1 - np.cos(math.pi * t / k)),
                   np.where(t < 6e-3 - k, 1.0, 0.5 * (1 + np.cos(math.pi * (t - 4e-3) / k))))
    assert np.max(np.abs(z - A * env * np.sin(W * t))) < 1e-12 * A


def test_peak_acceleration_is_over_the_whole_tap():
    """Gamma is the peak over the tap: the ramp's curvature adds to the carrier's A w^2.

    For a sine under a raised-cosine ramp of one cycle the peak is 1.049 A w^2 (the product
    rule: e'' z + 2 e' z' + e z''); longer ramps approach A w^2, a Hann window over 4 cycles
    stays within 0.1% of it. Grid error of the peak: < 1e-6.
    """
    plain = A * W**2 / G0
    assert Vibration(waveform="sine", envelope="none").gamma(A) == pytest.approx(plain, 1e-6)
    one = Vibration(waveform="sine", cycles=4, envelope="ramps", ramp_cycles=1).gamma(A)
    assert one / plain == pytest.approx(1.049, abs=2e-3)
    four = Vibration(waveform="sine", cycles=12, envelope="ramps", ramp_cycles=4).gamma(A)
    assert 1.0 - 1e-6 < four / plain < one / plain
    hann = Vibration(waveform="sine", cycles=4, envelope="hann").gamma(A)
    assert hann / plain == pytest.approx(1.0, abs=2e-3)


def test_a_null_tap_is_one_still_phase_of_the_same_length():
    vib = Vibration(cycles=4)
    (ph,) = vib.phases(0.0)
    assert ph.still and ph.cycles == 4
    assert vib.gamma(0.0) == 0.0


def test_modulate_merges_equal_frequencies_and_drops_zero_ones():
    # hann on one cycle: w - W = 0 vanishes, the third harmonic's w3 - W meets w1 + W
    c, w = drive.base_series("square", 2, A, W)
    _, ww = drive.modulate(c, w, 0.5, -0.5, W)
    assert len(ww) == len(set(ww.tolist())) and np.all(ww > 0)
    assert len(ww) < 3 * len(w)


def test_harmonics_beyond_viblin_terms_are_refused_with_an_envelope():
    with pytest.raises(ValueError, match="harmonics"):
        protocol.from_dict({"scene": {"vibration": {"harmonics": 11}},
                            "stages": [{"kind": "prepare"}]})
    with pytest.raises(ValueError, match="cycles"):
        protocol.from_dict({"scene": {"vibration": {"cycles": 1, "envelope": "ramps"}},
                            "stages": [{"kind": "prepare"}]})


# ------------------------------------------------------------------ the rendered deck

_VIBLIN = re.compile(r"^fix vib all move/mesh mesh cell viblin axis 0 0 1 order (\d+) "
                     r"amplitude (.*) phase (.*) period (.*)$", re.M)
_EXPR = re.compile(r"^variable (acell|vcell|geff|fcell|flid) equal (.*)$", re.M)


def _deck_phases(text: str) -> list[dict]:
    """Each phase of the deck: its viblin terms and its comoving-fluid expressions."""
    blocks = re.split(r"^# phase \d+ of \d+", text, flags=re.M)[1:]
    out = []
    for b in blocks:
        m = _VIBLIN.search(b)
        n = int(m.group(1))
        amp, phase, period = (np.array(g.split(), float) for g in m.group(2, 3, 4))
        assert len(amp) == len(phase) == len(period) == n
        exprs: dict[str, str] = {}
        for name, expr in _EXPR.findall(b):  # the phase's own (after the last: the static lid)
            exprs.setdefault(name, expr)
        cyc = int(re.search(r'if "\$\{ncyc\} < (\d+)"', b).group(1))
        out.append({"amp": amp, "phase": phase, "omega": 2 * np.pi / period, "cycles": cyc,
                    **exprs})
    return out


def _viblin(ph: dict, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """LIGGGHTS' viblin: z = sum C [cos(w t + p) - cos p], v = -sum C w sin(w t + p)."""
    arg = np.multiply.outer(t, ph["omega"]) + ph["phase"]
    z = (np.cos(arg) - np.cos(ph["phase"])) @ ph["amp"]
    v = -np.sin(arg) @ (ph["amp"] * ph["omega"])
    return z, v


def _liggghts_expr(expr: str, t: np.ndarray, nlid: float = 1.0) -> np.ndarray:
    return eval(expr.replace(deck.PHASE_TIME, "t"),
                {"sin": np.sin, "cos": np.cos, "t": t, "v_nlid": nlid})


@pytest.mark.parametrize("envelope", ["ramps", "hann"])
def test_rendered_deck_moves_the_cell_from_rest_to_rest(envelope):
    """From the deck's own text: every viblin phase and the fluid's a(t), v(t).

    The cell's velocity at both ends of the tap is zero, the displacement returns to zero at
    each phase's end, the velocity is continuous across phases, and the comoving fluid's v(t)
    and a(t) are those of the mesh (the derivative of its displacement).
    """
    proto = protocol.read("tiny")
    proto = protocol.from_dict({**_doc(proto), "scene": {
        **_doc(proto)["scene"], "vibration": {"cycles": 4, "envelope": envelope}}})
    text = deck.render_taps(proto, 2, 1, 1, "../x/end.restart", [], [])
    phases = _deck_phases(text)
    assert len(phases) == (3 if envelope == "ramps" else 1)
    assert sum(p["cycles"] for p in phases) == 4
    vmax = proto.scene.vibration.peak_speed(proto.stages[2].amplitude_m)
    amp = proto.stages[2].amplitude_m
    v_end_prev = 0.0
    for ph in phases:
        t_end = ph["cycles"] / F
        z, v = _viblin(ph, np.array([0.0, t_end]))
        assert abs(z[1]) < 1e-12 * amp  # back at the rest position
        assert abs(v[0] - v_end_prev) < 1e-12 * vmax  # continuous velocity
        v_end_prev = v[1]
        t = np.linspace(0, t_end, 2001)
        _, vt = _viblin(ph, t)
        assert np.max(np.abs(_liggghts_expr(ph["vcell"], t) - vt)) < 1e-9 * vmax
        # a(t) of the fluid is dv/dt of the mesh (central differences, O(h^2) error)
        h = t[1] - t[0]
        dv = np.gradient(vt, h)
        a = _liggghts_expr(ph["acell"], t)
        assert np.max(np.abs(a[2:-2] - dv[2:-2])) < 1e-4 * np.max(np.abs(a))
        _assert_forces_follow_the_cell(proto, ph, t, a, vt)
    assert abs(v_end_prev) < 1e-12 * vmax  # at rest when the tap ends


def _assert_forces_follow_the_cell(proto, ph: dict, t: np.ndarray, a: np.ndarray,
                                   v: np.ndarray) -> None:
    """The comoving-fluid and overburden forces of one phase, from their own deck lines.

    They hold a(t) and v(t) written out, never a reference to another variable: LIGGGHTS
    re-parses a referenced variable at every step and rounds its value to 15 digits.
    """
    scene = proto.scene
    r = scene.fluid.density_ratio(scene.beads)
    for name in ("geff", "fcell", "flid"):
        assert "v_" not in ph[name].replace("v_nlid", ""), (name, ph[name])
    g = scene.gravity
    assert np.allclose(_liggghts_expr(ph["geff"], t), g - r * a, rtol=1e-13, atol=0)
    drag = scene.fluid.drag_coefficient(scene.beads.diameter_m)
    assert np.allclose(_liggghts_expr(ph["fcell"], t), drag * v, rtol=1e-13,
                       atol=1e-13 * drag * np.max(np.abs(v)))
    lid = -float(re.sub(r"/v_nlid.*", "", ph["flid"]))
    assert lid > 0
    assert np.allclose(_liggghts_expr(ph["flid"], t), -lid * (1 + (1 - r) * a / g),
                       rtol=1e-13, atol=0)


def test_null_tap_deck_has_no_mover_and_the_same_duration():
    doc = _doc(protocol.read("tiny"))
    doc["stages"][2] = {"kind": "null", "taps": 2}
    proto = protocol.from_dict(doc)
    assert proto.stages[2].amplitude_m == 0.0
    text = deck.render_taps(proto, 2, 1, 2, "../x/end.restart", [], [])
    assert "viblin" not in text and "cdrag" not in text
    cyc = re.findall(r'if "\$\{ncyc\} < (\d+)"', text)
    assert [int(c) for c in cyc] == [proto.scene.vibration.cycles]


def test_a_null_stage_with_an_amplitude_is_refused():
    doc = _doc(protocol.read("tiny"))
    doc["stages"][2] = {"kind": "null", "taps": 2, "amplitude_m": 5e-8}
    with pytest.raises(ValueError, match="amplitude_m"):
        protocol.from_dict(doc)


def _doc(proto: protocol.Protocol) -> dict:
    """The TOML-like document of a protocol (its inputs)."""
    return proto.inputs()
