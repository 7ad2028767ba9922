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

Limits of the arithmetic: each rate is a root of the secular equation, bisected from its
nearest pole to a relative error of a few ulps (:func:`taplab.analysis.trap.spectral.spectrum`),
so the slowest rates (~1e-17 just below the transition) are as exact as the fast ones: the
mass defect stays at round-off, <= 3.3e-16 up to ``t = 1e9`` for ``x = 1e-3..100`` (a dense
eigensolver's absolute error of ~1e-16 had drifted it to 3e-8 to 9e-8 there, by a size that
depended on the LAPACK build and the processor). Every solve still checks the mass at its
last time and warns above 1e-9.
For a general initial state the renewed density ``G`` is summed by
partial fractions over the poles :math:`\lambda_i` and :math:`-\omega_{0,j}`, which can lose
digits when two poles nearly coincide; it is clipped at zero (``F`` itself keeps the positive
form above).

Stationary state (x > 1)
------------------------
:math:`P_s = F_s P_{rej}/\omega_y` with :math:`F_s = 1/\int\rho_{rej}/\omega\,du =
1/(x\ln(x/(x-1)))`, shared by both clocks (see :mod:`taplab.analysis.trap.forms`).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from taplab.analysis.trap import forms, inputs, spectral
from taplab.analysis.trap.solution import (
    MASS_TOL,
    AccuracyWarning,
    NotComputedError,
    State,
    TrapSolution,
    check_times,
    initial_response,
    yield_of,
)
from taplab.workflow.errors import InputError

__all__ = ["AccuracyWarning", "NotComputedError", "TrapModel", "TrapSolution", "check_times"]

Density = Callable[[np.ndarray, np.ndarray], np.ndarray]


def _positive(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InputError(name, value, "a number > 0") from None
    if not math.isfinite(v) or v <= 0:
        raise InputError(name, value, "a finite number > 0")
    return v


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
        self._cache: dict[tuple[int, int], State] = {}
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
        return forms.omega_paper(sigma_n, sigma_t, self.dsigma, self.mu)

    def p_rej_at(self, sigma_n: ArrayLike, sigma_t: ArrayLike) -> np.ndarray:
        """Rejuvenated density at ``(sigma_n, sigma_t)``."""
        if self._p_rej_fn is not None:
            return np.asarray(self._p_rej_fn(np.asarray(sigma_n, float),
                                             np.asarray(sigma_t, float)), float)
        return forms.p_rej_paper(sigma_n, sigma_t, self.sigma0, self.mu)

    def p0_at(self, sigma_n: ArrayLike, sigma_t: ArrayLike) -> np.ndarray:
        """Initial density at ``(sigma_n, sigma_t)``."""
        if self._p0_fn is not None:
            return np.asarray(self._p0_fn(np.asarray(sigma_n, float),
                                          np.asarray(sigma_t, float)), float)
        return self.p_rej_at(sigma_n, sigma_t)

    def resolution(self, level: int) -> tuple[int, float]:
        """``(nodes per panel, panel width)`` of resolution ``level`` (0 coarse, 1 fine)."""
        # the fine level has more nodes and narrower panels, so both error sources show
        return (self.nodes, self.panel) if level == 0 else (self.nodes + 4, 0.75 * self.panel)

    def _build(self, horizon: float, level: int) -> inputs.Measures:
        n, panel = self.resolution(level)
        if self._table is not None:
            tb = self._table
            return inputs.table_measures(tb["depth"], tb["omega"], tb["rho_rej"],
                                              tb["rho0"], horizon, n)
        if self._points is not None:
            pt = self._points
            return inputs.point_measures(pt["omega"], pt["p"], pt["m0"], horizon, n,
                                              panel / 2)
        if self.is_paper:
            return inputs.paper_measures(self.dsigma, self.sigma0, self.mu, horizon, n,
                                              panel)
        sn, st, w = inputs.cone_points(self.dsigma, self.sigma0, self.mu, n, panel,
                                            horizon)
        om = self.omega_at(sn, st)
        m0 = None if self._p0_fn is None else w * self.p0_at(sn, st)
        return inputs.point_measures(om, w * self.p_rej_at(sn, st), m0, horizon, n,
                                          panel / 2)

    def state(self, horizon: float, level: int) -> State:
        """Measures and modes valid up to ``horizon`` at resolution ``level`` (cached).

        The horizon is rounded up to a power of ten, so nearby requests share one state.
        """
        key = (max(0, math.ceil(math.log10(max(horizon, 1.0)) - 1e-9)), level)
        if key not in self._cache:
            meas = self._build(10.0 ** key[0], level)
            spec = spectral.spectrum(meas.omega_p, meas.p, conserved=meas.p_frozen < 1e-15,
                                     frozen=meas.p_frozen)
            self._cache[key] = State(meas, spec, initial_response(meas, spec))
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
        coarse = yield_of(self.state(horizon, 0), t, clock)
        fine = yield_of(self.state(horizon, 1), t, clock)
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
                       x=forms.trap_exponent(self.dsigma, self.sigma0, self.mu))
        return out
