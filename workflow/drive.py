"""The cell's motion during one tap: a train of cycles under a smooth envelope.

The piezo of the experiment moves the cell by smooth pulses; between the edges of its square
wave the cell is at rest. A bare sine series z(t) = sum_k C_k sin(w_k t) switched on at t = 0
starts at full speed (sum_k C_k w_k: 0.4 mm/s for the 50 nm fundamental at 1 kHz) and is
stopped dead when the tap ends: two velocity steps per tap, a shock the piezo never gives.

Here the series is multiplied by an envelope that is itself a short cosine series, so that the
product is again a finite sine series, which LIGGGHTS' ``move/mesh viblin`` integrates
exactly (the mesh moves with the analytic velocity; see ``shared/notes/liggghts.md``):

``none``   e(t) = 1 over the whole tap (the kicked drive, kept as a control).
``hann``   e(t) = sin^2(pi t / T_tap) = (1 - cos(2 pi t / T_tap)) / 2 over the whole tap.
``ramps``  raised-cosine ramps of K cycles at both ends, full amplitude between:
           e = (1 - cos(pi t / (K T))) / 2 rising, 1, then (1 + cos(pi t / (K T))) / 2 falling.

A tap is therefore a list of :class:`Phase` (one for ``none`` and ``hann``, up to three for
``ramps``), each a whole number of fundamental periods with its own sine series, started in
turn from the cell's rest position. With sin x cos y = [sin(x + y) + sin(x - y)] / 2 every
envelope term turns one harmonic into three sines. At every phase boundary the displacement
is zero and the velocity and acceleration are continuous; at both ends of the tap the cell's
displacement, velocity and acceleration vanish. A null tap (amplitude 0) is one still phase of
the same duration: the control against which a tap's effect is measured.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: viblin accepts at most this many terms (src/mesh_mover_linear.cpp: order <= 30).
MAX_TERMS = 30

ENVELOPES = ("ramps", "hann", "none")


@dataclass(frozen=True)
class Phase:
    """A part of a tap during which the cell follows one finite sine series.

    Attributes
    ----------
    cycles
        Duration in periods of the fundamental (a whole number, so the phase ends on the
        cell's rest position).
    amplitudes
        C_k (m) of z(t) = sum_k C_k sin(w_k t), t counted from the start of the phase.
    omegas
        w_k (rad/s), all > 0.
    """

    cycles: int
    amplitudes: np.ndarray
    omegas: np.ndarray

    @property
    def still(self) -> bool:
        """True for a phase without motion (a null tap)."""
        return len(self.amplitudes) == 0

    def kinematics(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Displacement (m), velocity (m/s), acceleration (m/s^2) at local times ``t``."""
        t = np.asarray(t, float)
        if self.still:
            z = np.zeros_like(t)
            return z, z.copy(), z.copy()
        ph = np.multiply.outer(t, self.omegas)
        c, w = self.amplitudes, self.omegas
        return np.sin(ph) @ c, np.cos(ph) @ (c * w), -np.sin(ph) @ (c * w**2)


def base_series(waveform: str, harmonics: int, amplitude_m: float,
                omega0: float) -> tuple[np.ndarray, np.ndarray]:
    """C_k (m) and w_k (rad/s) of the un-windowed motion.

    A square wave of half peak-to-peak ``amplitude_m`` from its odd harmonics 1, 3, ...,
    2n - 1 (C_k = 4 A / (pi k)), or a pure sine of amplitude A.
    """
    if waveform == "sine":
        return np.array([amplitude_m]), np.array([omega0])
    k = np.arange(1, 2 * harmonics, 2, dtype=float)
    return 4.0 * amplitude_m / (math.pi * k), omega0 * k


def modulate(c: np.ndarray, w: np.ndarray, a0: float, a1: float,
             big_omega: float) -> tuple[np.ndarray, np.ndarray]:
    """The series of (a0 + a1 cos(big_omega t)) * sum_k c_k sin(w_k t), merged and signed.

    sin(w t) cos(W t) = [sin((w + W) t) + sin((w - W) t)] / 2; a negative frequency is folded
    (sin(-x) = -sin x), zero frequencies vanish and equal frequencies are summed, so the result
    has the fewest terms viblin needs.
    """
    scale = max(float(np.max(w)), 1.0)
    omegas: list[float] = []
    amps: list[float] = []

    def add(amp: float, omega: float) -> None:
        if omega < 0:
            amp, omega = -amp, -omega
        if omega <= 1e-12 * scale or amp == 0.0:
            return
        for i, known in enumerate(omegas):
            if abs(known - omega) <= 1e-12 * scale:  # the same frequency from two harmonics
                amps[i] += amp
                return
        omegas.append(omega)
        amps.append(amp)

    for ck, wk in zip(c.tolist(), w.tolist(), strict=True):
        add(a0 * ck, wk)
        add(0.5 * a1 * ck, wk + big_omega)
        add(0.5 * a1 * ck, wk - big_omega)
    keep = sorted((om, a) for om, a in zip(omegas, amps, strict=True) if a != 0.0)
    return np.array([a for _, a in keep]), np.array([om for om, _ in keep])


def phases(waveform: str, harmonics: int, frequency_hz: float, cycles: int, envelope: str,
           ramp_cycles: int, amplitude_m: float) -> list[Phase]:
    """The phases of one tap of amplitude ``amplitude_m`` (a still phase if it is 0).

    Parameters
    ----------
    waveform, harmonics
        The carrier: ``"square"`` with its first ``harmonics`` odd harmonics, or ``"sine"``.
    frequency_hz
        Fundamental frequency.
    cycles
        Periods of the fundamental per tap.
    envelope
        One of :data:`ENVELOPES`.
    ramp_cycles
        Length K of each ramp of the ``ramps`` envelope, in periods; ``cycles >= 2 K``.
    amplitude_m
        Half peak-to-peak displacement of the carrier at full envelope.
    """
    omega0 = 2.0 * math.pi * frequency_hz
    if amplitude_m == 0.0:
        return [Phase(cycles, np.zeros(0), np.zeros(0))]
    c, w = base_series(waveform, harmonics, amplitude_m, omega0)
    if envelope == "none":
        return [Phase(cycles, c, w)]
    if envelope == "hann":
        return [Phase(cycles, *modulate(c, w, 0.5, -0.5, omega0 / cycles))]
    if envelope != "ramps":
        raise ValueError(f"unknown envelope {envelope!r}")
    ramp = omega0 / (2.0 * ramp_cycles)
    out = [Phase(ramp_cycles, *modulate(c, w, 0.5, -0.5, ramp))]
    if cycles > 2 * ramp_cycles:
        out.append(Phase(cycles - 2 * ramp_cycles, c, w))
    out.append(Phase(ramp_cycles, *modulate(c, w, 0.5, 0.5, ramp)))
    return out


def tap_kinematics(tap: list[Phase], frequency_hz: float,
                   t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Displacement, velocity and acceleration of the cell at times ``t`` since the tap began.

    Zero before the tap and after its end (the cell at rest).
    """
    t = np.asarray(t, float)
    z, v, a = (np.zeros_like(t) for _ in range(3))
    start = 0.0
    for ph in tap:
        end = start + ph.cycles / frequency_hz
        inside = (t >= start) & (t < end)
        if np.any(inside):
            zi, vi, ai = ph.kinematics(t[inside] - start)
            z[inside], v[inside], a[inside] = zi, vi, ai
        start = end
    return z, v, a


def peak_acceleration(tap: list[Phase], frequency_hz: float, harmonics: int) -> float:
    """Largest |acceleration| (m/s^2) over the whole tap, on a grid of 4096 points per period
    of the highest harmonic (its grid error is below 1e-6 of the peak)."""
    return float(max((_peak(ph, frequency_hz, harmonics, 2) for ph in tap), default=0.0))


def peak_speed(tap: list[Phase], frequency_hz: float, harmonics: int) -> float:
    """Largest |velocity| (m/s) of the cell over the whole tap."""
    return float(max((_peak(ph, frequency_hz, harmonics, 1) for ph in tap), default=0.0))


def _peak(ph: Phase, frequency_hz: float, harmonics: int, which: int) -> float:
    if ph.still:
        return 0.0
    n = 4096 * max(1, 2 * harmonics - 1) * ph.cycles
    t = np.linspace(0.0, ph.cycles / frequency_hz, min(n, 2_000_000) + 1)
    best = 0.0
    for chunk in np.array_split(t, max(1, len(t) // 200_000)):
        best = max(best, float(np.max(np.abs(ph.kinematics(chunk)[which]))))
    return best
