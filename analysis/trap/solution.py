"""Result of a trap-model solve: F, populations, tau and force distributions, in one clock.

:class:`TrapSolution` evaluates everything from the modes of :mod:`taplab.analysis.trap.model`
(see its docstring for the derivation): the not-yielded fraction from the populations at
``t_w``, ``tau`` by root finding on it, and the joint, normal and tangential distributions from
:math:`P = P_0 S + P_{rej} G`. Each quantity is computed at two resolutions; the difference is
kept in :attr:`TrapSolution.estimates` and raises an :class:`AccuracyWarning` above ``rtol``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike
from taplab.analysis.trap import inputs, spectral
from taplab.analysis.trap.spectral import CLOCKS, Spectrum
from taplab.workflow.errors import InputError

if TYPE_CHECKING:
    from taplab.analysis.trap.model import TrapModel

#: total-probability defect above which a solution warns
MASS_TOL = 1e-9


class AccuracyWarning(UserWarning):
    """A trap-model result is less accurate than the requested tolerance."""


class NotComputedError(RuntimeError):
    """A result was asked for before :meth:`TrapModel.solve` was called."""


def check_times(times: ArrayLike, clock: str, name: str = "times") -> np.ndarray:
    """Validate a time array: finite, >= 0, sorted; whole taps in the ``taps`` clock."""
    if clock not in CLOCKS:
        raise InputError("clock", clock, "one of " + ", ".join(CLOCKS))
    try:
        t = np.atleast_1d(np.asarray(times, float))
    except (TypeError, ValueError):
        raise InputError(name, times, "numbers >= 0 in increasing order") from None
    if t.ndim != 1 or t.size == 0 or not np.all(np.isfinite(t)):
        raise InputError(name, times, "a non-empty list of finite numbers")
    if np.any(t < 0):
        raise InputError(name, float(t[t < 0][0]), "times >= 0")
    if np.any(np.diff(t) < 0):
        raise InputError(name, times.tolist() if hasattr(times, "tolist") else times,
                         "times in increasing order")
    if clock == "taps" and np.any(t != np.round(t)):
        raise InputError(name, float(t[t != np.round(t)][0]),
                         "whole numbers of taps (clock=taps)")
    return t


@dataclass
class State:
    """Measures and modes for one horizon and one resolution."""

    meas: inputs.Measures
    spec: Spectrum
    extra: Spectrum | None = None  # exponential sum of F for a general initial state

    def response(self) -> Spectrum:
        """Modes whose weights give F (and G) from the initial state."""
        return self.spec if self.extra is None else self.extra


def initial_response(meas: inputs.Measures, spec: Spectrum) -> Spectrum | None:
    """F from a general initial state as one exponential sum (poles lam and -omega_0).

    ``c_j [S_j + G(omega_j)]`` split by partial fractions; used for ``G`` only, where it
    may lose digits when a pole of one set nearly meets one of the other (results are
    clipped at zero and their mass defect is checked).
    """
    if meas.starts_rejuvenated:
        return None
    c = meas.m0 * meas.omega_0
    den = spec.lam[:, None] + meas.omega_0[None, :]
    tiny = np.finfo(float).tiny
    den = np.where(np.abs(den) < tiny, tiny, den)
    a = spec.w * (c[None, :] / den).sum(axis=1)
    rest = c * (1.0 - (spec.w[:, None] / den).sum(axis=0))
    return Spectrum(lam=np.concatenate([spec.lam, -meas.omega_0]), w=np.concatenate([a, rest]))


def yield_of(state: State, t: np.ndarray, clock: str) -> np.ndarray:
    meas = state.meas
    if meas.starts_rejuvenated:
        return spectral.yield_from_injection(state.spec, t, clock)
    c = meas.m0 * meas.omega_0
    direct = spectral.evolve(-meas.omega_0[None, :], t[:, None], clock) @ c
    return direct + spectral.renewal_integral(state.spec, meas.omega_0, t, clock) @ c


def renewed(state: State, omega: np.ndarray, t: np.ndarray, clock: str) -> np.ndarray:
    """G(omega, t) of the actual initial state, shape (len(t), len(omega)), >= 0."""
    g = spectral.renewal_integral(state.response(), omega, t, clock)
    return np.maximum(g, 0.0)


@dataclass
class TrapSolution:
    """Result of :meth:`TrapModel.solve`; every quantity is in the clock :attr:`clock`.

    Attributes
    ----------
    clock
        ``"continuous"`` or ``"taps"``.
    t
        Times (taps in the ``taps`` clock).
    F
        Yield frequency at ``t``: rate per unit time, or fraction of contacts that yield at
        tap ``t + 1``.
    error_estimate
        Relative difference of ``F`` between two quadrature resolutions, per time.
    estimates
        The same for the other quantities, as they are evaluated (name -> largest difference
        relative to the largest value); above ``rtol`` an :class:`AccuracyWarning` is raised.
    """

    model: TrapModel
    clock: str
    t: np.ndarray
    F: np.ndarray
    error_estimate: np.ndarray
    horizon: float
    estimates: dict[str, float] = field(default_factory=dict)
    _warned: set[str] = field(default_factory=set, repr=False)

    def _st(self, horizon: float, level: int = 1) -> State:
        return self.model.state(max(horizon, self.horizon), level)

    def _compare(self, name: str, fine: np.ndarray, coarse: np.ndarray) -> np.ndarray:
        """Record the difference of two resolutions (relative to the largest value); warn."""
        fine = np.asarray(fine, float)
        ok = np.isfinite(fine) & np.isfinite(coarse)
        scale = float(np.max(np.abs(fine[ok]), initial=0.0))
        est = float(np.max(np.abs(fine[ok] - np.asarray(coarse)[ok]), initial=0.0)) / scale \
            if scale > 0 else 0.0
        self.estimates[name] = est
        if est > self.model.rtol:
            self._warn(name, f"{name}: error estimate {est:.2e} exceeds rtol="
                             f"{self.model.rtol:g}; raise nodes or lower panel")
        return fine

    def F_at(self, times: ArrayLike) -> np.ndarray:
        """Yield frequency at other times (same clock)."""
        t = check_times(times, self.clock)
        return yield_of(self._st(float(t[-1])), t, self.clock)

    # ---------------------------------------------------------------- populations
    def not_yielded(self, t_w: float, t: ArrayLike) -> np.ndarray:
        """Fraction of contacts that do not yield between ``t_w`` and ``t_w + t``.

        Parameters
        ----------
        t_w
            Waiting time (taps already applied, in the ``taps`` clock).
        t
            Increasing delays >= 0; in the ``taps`` clock real delays interpolate the
            survival factor :math:`(1-\\omega)^t` between whole taps.
        """
        t_w = float(check_times([t_w], "continuous", "t_w")[0])
        if self.clock == "taps" and t_w != round(t_w):
            raise InputError("t_w", t_w, "a whole number of taps (clock=taps)")
        dt = check_times(t, "continuous", "t")
        h = t_w + float(dt[-1])
        return self._compare("not_yielded", self._not_yielded(self._st(h), t_w, dt),
                             self._not_yielded(self._st(h, 0), t_w, dt))

    def _population(self, st: State, t_w: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Yield probabilities, masses and frozen mass of all contacts at ``t_w``."""
        meas, clock = st.meas, self.clock
        tw = np.array([t_w])
        g = renewed(st, meas.omega_p, tw, clock)[0]
        g_frozen = renewed(st, np.zeros(1), tw, clock)[0, 0]
        om0 = meas.omega_p if meas.starts_rejuvenated else meas.omega_0
        m0 = meas.p if meas.starts_rejuvenated else meas.m0
        f0 = meas.p_frozen if meas.starts_rejuvenated else meas.m0_frozen
        virgin = m0 * spectral.evolve(-om0, t_w, clock)
        return (np.concatenate([meas.omega_p, om0]), np.concatenate([meas.p * g, virgin]),
                f0 + meas.p_frozen * g_frozen)

    @staticmethod
    def _surviving(pop: tuple[np.ndarray, np.ndarray, float], dt: np.ndarray, clock: str
                   ) -> np.ndarray:
        om, m, frozen = pop
        c = spectral.evolve(-om[None, :], dt[:, None], clock) @ m + frozen
        return np.clip(c, 0.0, 1.0)

    def _not_yielded(self, st: State, t_w: float, dt: np.ndarray) -> np.ndarray:
        return self._surviving(self._population(st, t_w), dt, self.clock)

    def mass(self, times: ArrayLike) -> np.ndarray:
        """Total probability at ``times`` (one, up to round-off)."""
        t = check_times(times, self.clock)
        st = self._st(float(t[-1]))
        return np.array([self._not_yielded(st, float(x), np.zeros(1))[0] for x in t])

    def tau(self, t_w: ArrayLike, level: float = 0.9) -> np.ndarray:
        """Correlation time: the delay at which :meth:`not_yielded` falls to ``level``.

        The default ``level = 0.9`` is the delay after which 10 % of the contacts have yielded
        at least once. For ``level -> 1``, ``tau -> (1 - level)/F(t_w)``: the paper's
        "tau proportional to the inverse yield frequency". A low level such as ``1/e`` probes
        the deep traps and, for small ``dsigma/sigma0``, may never be reached, because the
        contacts deeper than ``dsigma ln t`` do not yield before ``t``: such a ``tau`` is
        returned as ``inf`` with an :class:`AccuracyWarning` (searched up to ``1e15``).
        """
        tws = check_times(t_w, self.clock, "t_w")
        if not 0 < level < 1:
            raise InputError("level", level, "a fraction in (0, 1)")
        fine = self._tau(tws, level, 1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", AccuracyWarning)
            coarse = self._tau(tws, level, 0)
        return self._compare("tau", fine, coarse)

    def _tau(self, tws: np.ndarray, level: float, resolution: int) -> np.ndarray:
        from scipy.optimize import brentq

        out = np.empty(tws.size)
        for k, tw in enumerate(tws):
            horizon = 10.0 ** math.ceil(math.log10(100.0 * max(tw, 1.0)))
            while True:
                pop = self._population(self._st(horizon, resolution), tw)
                grid = np.logspace(-9, math.log10(horizon), 8 * (9 + int(math.log10(horizon))))
                c = self._surviving(pop, grid, self.clock)
                below = np.nonzero(c <= level)[0]
                if below.size or horizon >= 1e15:
                    break
                horizon *= 1e3
            if not below.size:
                self._warn("tau", f"not_yielded stays above {level:.3g} up to 1e15 "
                                  f"after t_w={tw:g}; tau reported as inf")
                out[k] = np.inf
                continue
            j = below[0]
            if j == 0:
                out[k] = grid[0]
                continue

            def gap(logt: float, pop=pop) -> float:
                return float(self._surviving(pop, np.array([math.exp(logt)]), self.clock)[0]
                             ) - level

            out[k] = math.exp(brentq(gap, math.log(grid[j - 1]), math.log(grid[j]),
                                     xtol=1e-13, rtol=1e-13))
        return out

    # ---------------------------------------------------------------- distributions
    def _need_densities(self, what: str) -> None:
        if not self.model.has_densities:
            raise InputError(what, "a model built from tables or points",
                             "P_rej and P0 given as functions of (sigma_n, sigma_t)")

    def joint(self, sigma_n: ArrayLike, sigma_t: ArrayLike, t: float) -> np.ndarray:
        """Joint density :math:`P(\\sigma_n, \\sigma_t, t)` (zero outside the cone)."""
        self._need_densities("joint")
        t = float(check_times([t], self.clock, "t")[0])
        sn, st_ = np.broadcast_arrays(np.asarray(sigma_n, float), np.asarray(sigma_t, float))
        fine = self._joint(self._st(t), sn.ravel(), st_.ravel(), t)
        coarse = self._joint(self._st(t, 0), sn.ravel(), st_.ravel(), t)
        return self._compare("joint", fine, coarse).reshape(sn.shape)

    def _joint(self, st: State, sn: np.ndarray, stt: np.ndarray, t: float) -> np.ndarray:
        m = self.model
        om = np.clip(m.omega_at(sn, stt), 0.0, 1.0)
        g = renewed(st, om, np.array([t]), self.clock)[0]
        surv = spectral.evolve(-om, t, self.clock)
        return m.p0_at(sn, stt) * surv + m.p_rej_at(sn, stt) * g

    def normal_distribution(self, sigma_n: ArrayLike, t: float) -> np.ndarray:
        """Normal-force density :math:`\\int_0^{\\mu\\sigma_n} P\\,d\\sigma_t` at time ``t``."""
        self._need_densities("normal_distribution")
        t = float(check_times([t], self.clock, "t")[0])
        sn = np.atleast_1d(np.asarray(sigma_n, float))
        m = self.model
        out = np.zeros((2, sn.size))
        for level in (0, 1):
            st = self._st(t, level)
            nodes, panel = m.resolution(level)
            for k, s in enumerate(sn):
                if s <= 0:
                    continue
                edges = spectral.depth_edges(m.dsigma, m.mu * s, m.mu * s, panel,
                                                  graded=False)
                u, w = spectral.gauss_panels(edges, nodes)
                out[level, k] = w @ self._joint(st, np.full(u.size, s), m.mu * s - u, t)
        res = self._compare("normal_distribution", out[1], out[0])
        return res.reshape(np.shape(sigma_n)) if np.ndim(sigma_n) else res[0]

    def tangential_distribution(self, sigma_n: float, sigma_t: ArrayLike, t: float,
                                conditional: bool = False) -> np.ndarray:
        """Density over ``sigma_t`` at fixed ``sigma_n``: joint, or conditional on ``sigma_n``."""
        p = self.joint(np.full(np.shape(sigma_t), float(sigma_n)), sigma_t, t)
        if conditional:
            p = p / self.normal_distribution(float(sigma_n), t)
        return p

    def _warn(self, key: str, message: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            warnings.warn(f"trap model: {message}", AccuracyWarning, stacklevel=3)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary: clock, times, F, error estimate and the model's parameters."""
        return {"clock": self.clock, "t": self.t.tolist(), "F": self.F.tolist(),
                "error_estimate": self.error_estimate.tolist(), **self.model.describe()}
