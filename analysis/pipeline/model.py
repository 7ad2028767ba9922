"""The trap model on its own (``taplab model``): F(t), tau(t_w), the paper's Fig. 4.

:func:`solve_model` solves the paper's model (:mod:`taplab.analysis.trap`) for one set of
parameters and writes what was asked: a JSON file, an HDF5 file of the model's own, the
figures.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from taplab.analysis.trap import figures as trap_figures
from taplab.analysis.trap import forms as trap_forms
from taplab.analysis.trap.model import AccuracyWarning, TrapModel
from taplab.workflow import store
from taplab.workflow.errors import InputError


@dataclass
class ModelOptions:
    """What ``taplab model`` solves and writes; the fields mirror its options."""

    dsigma: float
    sigma0: float = 1.0
    mu: float = 1.0
    clock: str = "continuous"
    times: Sequence[float] = (1, 10, 100, 1000, 10000)
    tau: bool = False
    level: float = 0.9
    nodes: int = 8
    rtol: float = 1e-6
    out: Path | None = None
    h5: Path | None = None
    figure: Path | None = None


def solve_model(args: ModelOptions) -> dict[str, Any]:
    """Solve the model at ``args.times``; returns the JSON-ready result (with ``warnings``).

    Raises
    ------
    InputError
        On a parameter outside its range.
    """
    times = list(args.times)
    if not 0 < args.level < 1:
        raise InputError("--level", args.level, "a fraction in (0, 1)")
    messages: list[str] = []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", AccuracyWarning)
        model = TrapModel(args.dsigma, args.sigma0, args.mu, nodes=args.nodes, rtol=args.rtol)
        sol = model.solve(times, args.clock)
        out = sol.to_dict()
        out["F_first_tap_exact"] = trap_forms.first_tap_yield(args.dsigma, args.sigma0, args.mu)
        x = out["x"]
        out["regime"] = "stationary (x > 1)" if x > 1 else "aging (x <= 1)"
        if x > 1:
            out["F_stationary_exact"] = trap_forms.stationary_yield(args.dsigma, args.sigma0,
                                                                    args.mu)
        if args.tau:
            out["tau_level"] = args.level
            out["tau"] = sol.tau(times, level=args.level).tolist()
        if args.figure is not None:
            out["figures"] = _figures(args, out)
    messages = [str(w.message) for w in caught if issubclass(w.category, AccuracyWarning)]
    out["warnings"] = messages
    if args.out is not None:
        store.write_json_atomic(args.out, out)
    if args.h5 is not None:
        write_h5(args.h5, out)
    return out


def _figures(args: ModelOptions, out: dict) -> dict:
    d = args.figure
    d.mkdir(parents=True, exist_ok=True)
    fig4 = trap_figures.figure_distributions(d / "trap_fig4.png", args.dsigma, args.sigma0,
                                             args.clock)
    expo = trap_figures.figure_exponents(d / "trap_exponents.png", args.dsigma, args.sigma0,
                                         level=args.level)
    measured = {clock: trap_figures.measure_exponents(args.dsigma, args.sigma0, clock,
                                                      (10.0, 1e4), (args.level,))
                for clock in ("continuous", "taps")}
    store.write_json_atomic(d / "trap_exponents.json", measured)
    return {"fig4": str(fig4), "exponents": str(expo),
            "exponents_json": str(d / "trap_exponents.json")}


def finite(obj: Any) -> Any:
    """JSON has no inf or NaN (an unreachable tau is inf): write them as null."""
    if isinstance(obj, dict):
        return {k: finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def write_h5(path: Path, out: dict) -> None:
    """Write t, F, its error estimate (and tau) to the group /trap_model of the file ``path``.

    The file is the model's own (``taplab model --h5``), not a run's ``run.h5``.
    """
    import h5py

    # times are counted in taps (the model's time unit), F per tap: both dimensionless
    with store.atomic_path(path) as tmp, h5py.File(tmp, "w") as h5:
        g = h5.create_group("trap_model")
        for key in ("clock", "forms", "regime"):
            g.attrs[key] = out[key]
        for key in ("dsigma", "sigma0", "mu", "x"):
            g.attrs[key] = out[key]
        store.put(g, "t", out["t"], "1", "time in taps (model time unit)")
        store.put(g, "F", out["F"], "1", "yield frequency: fraction of contacts per tap")
        store.put(g, "error_estimate", out["error_estimate"], "1",
                  "relative difference of F between two quadrature resolutions")
        if "tau" in out:
            store.put(g, "tau", out["tau"], "1", f"taps until the not-yielded fraction falls "
                      f"to {out['tau_level']:g}")
