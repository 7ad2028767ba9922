r"""The mean-field contact (trap) model of Kabla & Debrégeas, solved exactly and fast.

Model
-----
Independent contacts carry forces :math:`(\sigma_n, \sigma_t)` in the cone
:math:`0 \le \sigma_t \le \mu\sigma_n`, with density :math:`P(\sigma_n, \sigma_t, t)`. A tap
makes a contact yield with probability :math:`\omega_y(\sigma_n, \sigma_t)`; a yielded contact
is re-drawn from :math:`P_{rej}`. In the paper's continuous clock

.. math::

    \partial_t P = -\omega_y P + P_{rej} F(t), \qquad F(t) = \iint \omega_y P,

and in the per-tap clock (a tap is a discrete event)
:math:`P_{n+1} = (1-\omega_y) P_n + P_{rej} F_n`, :math:`F_n = \iint \omega_y P_n`:
``F[n]`` is the fraction of contacts that yield at tap ``n + 1``, after ``n`` taps. Both
conserve :math:`\iint P = 1` because :math:`\iint P_{rej} = 1`. The paper's forms are
:math:`\omega_y = e^{-(\mu\sigma_n - \sigma_t)/\delta\sigma}`,
:math:`P_{rej} = e^{-\sigma_n/\sigma_0}/(\mu\sigma_0\sigma_n)`, :math:`P(0) = P_{rej}`.

Exact solution in terms of F
----------------------------
Each point of the cone evolves linearly once :math:`F` is known. With the survival factor
:math:`S_\omega(t) = e^{-\omega t}` (continuous) or :math:`(1-\omega)^t` (taps),

.. math::

    P(\sigma, t) = P_0(\sigma)\,S_{\omega(\sigma)}(t) + P_{rej}(\sigma)\,G(\omega(\sigma), t),
    \qquad G(\omega, t) = \int_0^t F(s)\,S_\omega(t-s)\,ds

(for taps the integral is :math:`\sum_{k<n} F_k (1-\omega)^{n-1-k}`). So the joint density,
the normal-force distribution :math:`\int P\,d\sigma_t` and the tangential distribution at a
fixed :math:`\sigma_n` follow exactly from :math:`F`, and a point enters only through its
yield probability :math:`\omega`.

The structure: everything depends on omega alone
------------------------------------------------
Inserting this into the definition of :math:`F` shows that :math:`F` depends on
:math:`P_{rej}` and :math:`P_0` only through their distributions over :math:`\omega`, i.e. for
the paper's :math:`\omega_y` over the trap depth :math:`u = \mu\sigma_n - \sigma_t`. The depth
marginal of the paper's :math:`P_{rej}` is

.. math::

    \rho_{rej}(u) = \int_{u/\mu}^\infty \frac{e^{-s/\sigma_0}}{\mu\sigma_0 s}\,ds
    = \frac{E_1(u/\mu\sigma_0)}{\mu\sigma_0},

and the two-dimensional problem closes on :math:`\rho(u, t)`:
:math:`\partial_t\rho = -\omega(u)\rho + \rho_{rej}(u) F`, :math:`F = \int\omega\rho\,du`.
In the escape time :math:`\tau = 1/\omega = e^{u/\delta\sigma}` the rejuvenated density is
:math:`\psi(\tau) \propto \tau^{-1-x}/\ln\tau` for large :math:`\tau`, with
:math:`x = \delta\sigma/(\mu\sigma_0)`: Bouchaud's trap model with exponent ``x``, whose glass
transition at ``x = 1`` is the paper's statement that the dynamics is stationary for
:math:`\delta\sigma > \sigma_0` and ages for ever below.

A diagonal-plus-rank-one matrix
-------------------------------
A quadrature of the measure (nodes :math:`\omega_j`, rejuvenated masses :math:`p_j` rescaled
so that :math:`\sum p = 1` exactly) gives, for the masses :math:`m_j` of the nodes,
:math:`\dot m = A m` with :math:`A = -\mathrm{diag}(\omega) + p\,\omega^T`, and
:math:`m_{n+1} = (I + A) m_n` per tap. With :math:`D = \mathrm{diag}(\sqrt{p/\omega})`,
:math:`D^{-1} A D = -\mathrm{diag}(\omega) + s s^T`, :math:`s = \sqrt{p\,\omega}`, is symmetric;
its eigen-decomposition :math:`Q \Lambda Q^T` yields, from :math:`m(0) = p`,

.. math::

    F(t) = \sum_i w_i e^{\lambda_i t}, \qquad F_n = \sum_i w_i (1 + \lambda_i)^n, \qquad
    w_i = (Q^T s)_i^2 > 0,

with :math:`-\max\omega \le \lambda_i \le 0`. Both are sums of positive terms: no time
stepping, no cancellation, any :math:`t` at the same cost, and :math:`F \ge 0`. Then
:math:`G(\omega, t) = \sum_i w_i \phi(\lambda_i, -\omega, t)` with the positive kernel
:math:`\phi(a, b, t) = (e^{at} - e^{bt})/(a - b)` (taps: :math:`((1+a)^n - (1+b)^n)/(a - b)`),
evaluated as (largest mode) x (ratio in [0, t]). For another initial state with masses
:math:`m_{0,j}` at :math:`\omega_{0,j}`, the first yields :math:`c_j = m_{0,j}\omega_{0,j}`
restart the rejuvenated response, so
:math:`F = \sum_j c_j\,[S_{\omega_{0,j}}(t) + G(\omega_{0,j}, t)]`, again a positive sum.

Quadrature and its error
------------------------
For the paper's forms the nodes are Gauss-Legendre panels in ``u`` of width
``panel`` x :math:`\min(\delta\sigma, \mu\sigma_0)` (the scales of :math:`\omega` and of
:math:`E_1`); the first panel, which holds the logarithmic singularity of :math:`E_1` at
``u = 0``, gets a Gauss rule for the weight :math:`E_1` itself (Lanczos on a geometrically
graded fine rule), so the singularity costs no extra nodes. Contacts with
:math:`\omega\,t_{max} < 10^{-11}` cannot yield before the last time asked for: they are
lumped into a frozen reservoir (``omega = 0``), so the matrix stays small (~200 nodes)
whatever :math:`t_{max}` and the mass stays one. General inputs (any
:math:`\omega_y, P_{rej}, P_0` as functions or on points of the cone) are sampled on a fine
cone quadrature and reduced by Gauss rules per panel of :math:`-\ln\omega` (Lanczos on the
discrete measure): the same diagonal-plus-rank-one structure, on a few hundred nodes. Each
solve is done at two resolutions; the finer one is returned, their difference is the
``error_estimate`` (and :attr:`TrapSolution.estimates` for the other quantities) and an
:class:`AccuracyWarning` is raised when it exceeds ``rtol``.

Limits of the arithmetic: LAPACK gives the rates to an absolute ~1e-16 (MRRR keeps the slow
ones much better than divide and conquer). The mass defect stays below ~2e-13 up to
``t = 1e9`` except just below the transition (``0.7 < x < 1``), where the deep traps form a
near-degenerate cluster of rates near 0 and the mass drifts by ~3e-17 per unit time (5e-10 to
3e-8 at ``t = 1e9``); every solve checks the mass at its last time and warns above 1e-9.
For a general initial state the renewed density ``G`` is summed by
partial fractions over the poles :math:`\lambda_i` and :math:`-\omega_{0,j}`, which can lose
digits when two poles nearly coincide; it is clipped at zero (``F`` itself keeps the positive
form above).

Stationary state (x > 1)
------------------------
:math:`P_s = F_s P_{rej}/\omega_y` with :math:`F_s = 1/\int\rho_{rej}/\omega\,du =
1/(x\ln(x/(x-1)))`, shared by both clocks (see :mod:`taplab.analysis.trap_forms`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from taplab.analysis import trap_forms, trap_inputs, trap_spectral
from taplab.analysis.trap_spectral import CLOCKS, Spectrum
from taplab.workflow.errors import InputError

__all__ = ["AccuracyWarning", "NotComputedError", "TrapModel", "TrapSolution"]


#: total-probability defect above which a solution warns
MASS_TOL = 1e-9


class AccuracyWarning(UserWarning):
    """A trap-model result is less accurate than the requested tolerance."""


class NotComputedError(RuntimeError):
    """A result was asked for before :meth:`TrapModel.solve` was called."""


Density = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(name, value, "a number > 0") from None
    if not math.isfinite(v) or v <= 0:
        raise InputError(name, value, "a finite number > 0")
    return v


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
class _State:
    """Measures and modes for one horizon and one resolution."""

    meas: trap_inputs.Measures
    spec: Spectrum
    extra: Spectrum | None = None  # exponential sum of F for a general initial state

    def response(self) -> Spectrum:
        """Modes whose weights give F (and G) from the initial state."""
        return self.spec if self.extra is None else self.extra


class TrapModel:
    """Mean-field trap model; the paper's forms unless functions or tables are given.

    Parameters
    ----------
    dsigma
        Mean force fluctuation of a tap, :math:`\\overline{\\delta\\sigma}` (> 0), in the unit
        of ``sigma0``.
    sigma0
        Mean normal force of the rejuvenated distribution (> 0).
    mu
        Friction coefficient (> 0); the paper uses 1.
    omega, p_rej, p0
        Optional callables ``f(sigma_n, sigma_t) -> array`` replacing the paper's yield
        probability, rejuvenated density and initial density (``p0=None`` starts from
        :math:`P_{rej}`). Densities must integrate to one on the cone.
    nodes
        Gauss nodes per panel (accuracy grows quickly with it; 8 gives ~1e-9).
    panel
        Panel width in units of ``min(dsigma, mu sigma0)``.
    rtol
        Relative accuracy below which no :class:`AccuracyWarning` is raised.

    Examples
    --------
    >>> sol = TrapModel(0.05).solve([1, 10, 100])
    >>> sol.clock, sol.F.round(4).tolist()
    ('continuous', [0.1001, 0.0179, 0.002])
    """

    def __init__(self, dsigma: float, sigma0: float = 1.0, mu: float = 1.0, *,
                 omega: Density | None = None, p_rej: Density | None = None,
                 p0: Density | None = None, nodes: int = 8, panel: float = 2.0,
                 rtol: float = 1e-6):
        self.dsigma = _positive("dsigma", dsigma)
        self.sigma0 = _positive("sigma0", sigma0)
        self.mu = _positive("mu", mu)
        if int(nodes) != nodes or not 2 <= int(nodes) <= 64:
            raise InputError("nodes", nodes, "an integer in [2, 64]")
        self.nodes = int(nodes)
        self.panel = _positive("panel", panel)
        self.rtol = _positive("rtol", rtol)
        for name, fn in (("omega", omega), ("p_rej", p_rej), ("p0", p0)):
            if fn is not None and not callable(fn):
                raise InputError(name, type(fn).__name__, "a callable f(sigma_n, sigma_t)")
        self._omega_fn = omega
        self._p_rej_fn = p_rej
        self._p0_fn = p0
        self._table: dict[str, np.ndarray | None] | None = None
        self._points: dict[str, np.ndarray | None] | None = None
        self._cache: dict[tuple[int, int], _State] = {}
        self._last: TrapSolution | None = None

    # ------------------------------------------------------------------ other inputs
    @classmethod
    def from_depth_table(cls, depth: ArrayLike, omega: ArrayLike, rho_rej: ArrayLike,
                         rho0: ArrayLike | None = None, *, nodes: int = 8,
                         rtol: float = 1e-6) -> TrapModel:
        """Model from tables over the depth ``u = mu sigma_n - sigma_t``.

        Parameters
        ----------
        depth
            Increasing depths in units of the mean normal force (as DEM gives them).
        omega
            Yield probability per tap at each depth, in (0, 1].
        rho_rej, rho0
            Rejuvenated and initial depth densities (per unit depth); ``rho0=None`` starts
            from ``rho_rej``. Interpolated linearly, ``omega`` log-linearly.

        Notes
        -----
        Force distributions need :math:`P_{rej}(\\sigma_n, \\sigma_t)`; from a depth table only
        ``F``, the not-yielded fraction and ``tau`` are available.
        """
        model = cls(1.0, 1.0, 1.0, nodes=nodes, rtol=rtol)
        model._table = {"depth": np.asarray(depth, float), "omega": np.asarray(omega, float),
                        "rho_rej": np.asarray(rho_rej, float),
                        "rho0": None if rho0 is None else np.asarray(rho0, float)}
        model._build(1.0, 0)  # validates the tables now rather than at solve time
        return model

    @classmethod
    def from_points(cls, weight: ArrayLike, omega: ArrayLike, p_rej: ArrayLike,
                    p0: ArrayLike | None = None, *, nodes: int = 8, rtol: float = 1e-6
                    ) -> TrapModel:
        """Model from values at points of the cone (e.g. the cells of a grid).

        Parameters
        ----------
        weight
            Quadrature weight (cell area) of each point.
        omega, p_rej, p0
            Yield probability and densities at the points; ``p0=None`` starts from ``p_rej``.
        """
        w = np.asarray(weight, float).ravel()
        model = cls(1.0, 1.0, 1.0, nodes=nodes, rtol=rtol)
        model._points = {"omega": np.asarray(omega, float).ravel(),
                         "p": w * np.asarray(p_rej, float).ravel(),
                         "m0": None if p0 is None else w * np.asarray(p0, float).ravel()}
        model._build(1.0, 0)
        return model

    # ------------------------------------------------------------------ discretisation
    @property
    def is_paper(self) -> bool:
        """True when all three ingredients are the paper's forms."""
        return (self._table is None and self._points is None and self._omega_fn is None
                and self._p_rej_fn is None and self._p0_fn is None)

    @property
    def has_densities(self) -> bool:
        """True when force distributions can be evaluated (forms given as functions)."""
        return self._table is None and self._points is None

    def omega_at(self, sigma_n: ArrayLike, sigma_t: ArrayLike) -> np.ndarray:
        """Yield probability at forces ``(sigma_n, sigma_t)``."""
        if self._omega_fn is not None:
            return np.asarray(self._omega_fn(np.asarray(sigma_n, float),
                                             np.asarray(sigma_t, float)), float)
        return trap_forms.omega_paper(sigma_n, sigma_t, self.dsigma, self.mu)

    def p_rej_at(self, sigma_n: ArrayLike, sigma_t: ArrayLike) -> np.ndarray:
        """Rejuvenated density at ``(sigma_n, sigma_t)``."""
        if self._p_rej_fn is not None:
            return np.asarray(self._p_rej_fn(np.asarray(sigma_n, float),
                                             np.asarray(sigma_t, float)), float)
        return trap_forms.p_rej_paper(sigma_n, sigma_t, self.sigma0, self.mu)

    def p0_at(self, sigma_n: ArrayLike, sigma_t: ArrayLike) -> np.ndarray:
        """Initial density at ``(sigma_n, sigma_t)``."""
        if self._p0_fn is not None:
            return np.asarray(self._p0_fn(np.asarray(sigma_n, float),
                                          np.asarray(sigma_t, float)), float)
        return self.p_rej_at(sigma_n, sigma_t)

    def _resolution(self, level: int) -> tuple[int, float]:
        # the refined level: more nodes and narrower panels, so both error sources show
        return (self.nodes, self.panel) if level == 0 else (self.nodes + 4, 0.75 * self.panel)

    def _build(self, horizon: float, level: int) -> trap_inputs.Measures:
        n, panel = self._resolution(level)
        if self._table is not None:
            tb = self._table
            return trap_inputs.table_measures(tb["depth"], tb["omega"], tb["rho_rej"],
                                              tb["rho0"], horizon, n)
        if self._points is not None:
            pt = self._points
            return trap_inputs.point_measures(pt["omega"], pt["p"], pt["m0"], horizon, n,
                                              panel / 2)
        if self.is_paper:
            return trap_inputs.paper_measures(self.dsigma, self.sigma0, self.mu, horizon, n,
                                              panel)
        sn, st, w = trap_inputs.cone_points(self.dsigma, self.sigma0, self.mu, n, panel,
                                            horizon)
        om = self.omega_at(sn, st)
        m0 = None if self._p0_fn is None else w * self.p0_at(sn, st)
        return trap_inputs.point_measures(om, w * self.p_rej_at(sn, st), m0, horizon, n,
                                          panel / 2)

    def _state(self, horizon: float, level: int) -> _State:
        key = (max(0, math.ceil(math.log10(max(horizon, 1.0)) - 1e-9)), level)
        if key not in self._cache:
            meas = self._build(10.0 ** key[0], level)
            spec = trap_spectral.spectrum(meas.omega_p, meas.p, conserved=meas.p_frozen < 1e-15)
            self._cache[key] = _State(meas, spec, _initial_response(meas, spec))
        return self._cache[key]

    # ------------------------------------------------------------------ solving
    def solve(self, times: ArrayLike, clock: str = "continuous") -> TrapSolution:
        """Yield frequency ``F`` at ``times`` in the given clock, with an error estimate.

        Parameters
        ----------
        times
            Increasing times >= 0 (taps when ``clock="taps"``, whole numbers).
        clock
            ``"continuous"`` (the paper's ODE) or ``"taps"`` (one map per tap).

        Returns
        -------
        TrapSolution
            Result object; further quantities are evaluated from it on demand.
        """
        t = check_times(times, clock)
        horizon = max(1.0, float(t[-1]))
        coarse = _yield(self._state(horizon, 0), t, clock)
        fine = _yield(self._state(horizon, 1), t, clock)
        err = np.abs(coarse - fine) / np.maximum(fine, np.finfo(float).tiny)
        sol = TrapSolution(self, clock, t, fine, err, horizon)
        if np.any(err > self.rtol):
            warnings.warn(
                f"trap model: F relative error estimate {err.max():.2e} exceeds rtol="
                f"{self.rtol:g} (dsigma/sigma0={self.dsigma / self.sigma0:g}, nodes="
                f"{self.nodes}); raise nodes or lower panel", AccuracyWarning, stacklevel=2)
        # conservation is exact in exact arithmetic: its defect at the last time measures
        # the round-off of the slowest modes, which the two resolutions share
        defect = abs(float(sol.mass(t[-1:])[0]) - 1.0)
        sol.estimates["mass_defect"] = defect
        if defect > MASS_TOL:
            warnings.warn(f"trap model: total probability off by {defect:.1e} at t={t[-1]:g} "
                          f"(round-off of the slowest modes)", AccuracyWarning, stacklevel=2)
        self._last = sol
        return sol

    @property
    def last_solution(self) -> TrapSolution:
        """The result of the latest :meth:`solve`; raises :class:`NotComputedError` before."""
        if self._last is None:
            raise NotComputedError("TrapModel.solve(times, clock) has not been called yet")
        return self._last

    def describe(self) -> dict[str, Any]:
        """Parameters as a JSON-ready mapping."""
        kind = ("depth table" if self._table is not None else "points"
                if self._points is not None else "paper" if self.is_paper else "functions")
        out: dict[str, Any] = {"forms": kind, "nodes": self.nodes, "panel": self.panel,
                               "rtol": self.rtol}
        if kind in ("paper", "functions"):
            out.update(dsigma=self.dsigma, sigma0=self.sigma0, mu=self.mu,
                       x=trap_forms.trap_exponent(self.dsigma, self.sigma0, self.mu))
        return out


def _initial_response(meas: trap_inputs.Measures, spec: Spectrum) -> Spectrum | None:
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


def _yield(state: _State, t: np.ndarray, clock: str) -> np.ndarray:
    meas = state.meas
    if meas.starts_rejuvenated:
        return trap_spectral.yield_from_injection(state.spec, t, clock)
    c = meas.m0 * meas.omega_0
    direct = trap_spectral.evolve(-meas.omega_0[None, :], t[:, None], clock) @ c
    return direct + trap_spectral.renewal_integral(state.spec, meas.omega_0, t, clock) @ c


def _renewed(state: _State, omega: np.ndarray, t: np.ndarray, clock: str) -> np.ndarray:
    """G(omega, t) of the actual initial state, shape (len(t), len(omega)), >= 0."""
    g = trap_spectral.renewal_integral(state.response(), omega, t, clock)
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

    def _st(self, horizon: float, level: int = 1) -> _State:
        return self.model._state(max(horizon, self.horizon), level)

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
        return _yield(self._st(float(t[-1])), t, self.clock)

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

    def _population(self, st: _State, t_w: float) -> tuple[np.ndarray, np.ndarray, float]:
        """Yield probabilities, masses and frozen mass of all contacts at ``t_w``."""
        meas, clock = st.meas, self.clock
        tw = np.array([t_w])
        g = _renewed(st, meas.omega_p, tw, clock)[0]
        g_frozen = _renewed(st, np.zeros(1), tw, clock)[0, 0]
        om0 = meas.omega_p if meas.starts_rejuvenated else meas.omega_0
        m0 = meas.p if meas.starts_rejuvenated else meas.m0
        f0 = meas.p_frozen if meas.starts_rejuvenated else meas.m0_frozen
        virgin = m0 * trap_spectral.evolve(-om0, t_w, clock)
        return (np.concatenate([meas.omega_p, om0]), np.concatenate([meas.p * g, virgin]),
                f0 + meas.p_frozen * g_frozen)

    @staticmethod
    def _surviving(pop: tuple[np.ndarray, np.ndarray, float], dt: np.ndarray, clock: str
                   ) -> np.ndarray:
        om, m, frozen = pop
        c = trap_spectral.evolve(-om[None, :], dt[:, None], clock) @ m + frozen
        return np.clip(c, 0.0, 1.0)

    def _not_yielded(self, st: _State, t_w: float, dt: np.ndarray) -> np.ndarray:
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

    def _joint(self, st: _State, sn: np.ndarray, stt: np.ndarray, t: float) -> np.ndarray:
        m = self.model
        om = np.clip(m.omega_at(sn, stt), 0.0, 1.0)
        g = _renewed(st, om, np.array([t]), self.clock)[0]
        surv = trap_spectral.evolve(-om, t, self.clock)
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
            nodes, panel = m._resolution(level)
            for k, s in enumerate(sn):
                if s <= 0:
                    continue
                edges = trap_spectral.depth_edges(m.dsigma, m.mu * s, m.mu * s, panel,
                                                  graded=False)
                u, w = trap_spectral.gauss_panels(edges, nodes)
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
