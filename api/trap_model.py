"""The trap model in one call: :func:`solve_trap_model`, what ``taplab model --json`` prints.

For more (force distributions, tau(t_w) at other levels, other forms of omega_y and P_rej)
use :class:`taplab.analysis.trap.model.TrapModel` itself, which ``taplab.TrapModel`` is.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from taplab.analysis.pipeline.model import ModelOptions, solve_model
from taplab.workflow import store
from taplab.workflow.errors import InputError


def solve_trap_model(dsigma: float, times: Sequence[float] | float = (1, 10, 100, 1000, 10000), *,
                     sigma0: float = 1.0, mu: float = 1.0, clock: str = "continuous",
                     tau: bool = False, level: float = 0.9) -> dict[str, Any]:
    """The paper's trap model solved at ``times``: F, its error estimate, the regime.

    Parameters
    ----------
    dsigma
        Mean force fluctuation of a tap, in the unit of ``sigma0`` (> 0); the model's
        ``x = dsigma / (mu sigma0)``.
    times
        Increasing times >= 0 (taps when ``clock="taps"``, whole numbers).
    sigma0, mu
        Mean normal force of the renewed contacts and the friction coefficient (> 0).
    clock
        ``"continuous"`` (the paper's equation) or ``"taps"`` (one map per tap).
    tau
        Also give tau(t_w) at ``times``: the lag at which a fraction ``level`` of the
        contacts present at t_w have not yielded.
    level
        That fraction, in (0, 1).

    Returns
    -------
    dict
        Plain numbers and lists, as ``taplab model --json`` prints them: ``clock``, ``t``,
        ``F`` (rate per unit time, or fraction of contacts yielding at tap ``t + 1``),
        ``error_estimate``, ``x``, ``regime``, ``F_first_tap_exact``, ``F_stationary_exact``
        (x > 1), ``tau`` (with ``tau=True``), ``warnings``.

    Raises
    ------
    InputError
        For a parameter out of its range (named).
    """
    if isinstance(level, bool) or not isinstance(level, int | float) or not 0 < level < 1:
        raise InputError("level", level, "a fraction in (0, 1)")
    if isinstance(times, int | float):
        times = [times]
    out = solve_model(ModelOptions(dsigma=dsigma, sigma0=sigma0, mu=mu, clock=clock,
                                   times=times, tau=tau, level=level))
    return store.jsonable(out)
