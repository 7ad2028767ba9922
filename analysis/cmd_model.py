"""``taplab model``: the mean-field trap model's yield frequency, Fig. 4 and aging exponents."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from taplab.workflow.errors import InputError

HELP = "solve the mean-field trap model: F(t), tau(t_w), the paper's Fig. 4"


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``model`` subcommand."""
    p = subparsers.add_parser(
        "model", help=HELP,
        description=(
            "Solve the contact trap model of Kabla & Debregeas (PRL 92, 035501, 2004) with the "
            "paper's forms omega_y = exp(-(mu sigma_n - sigma_t)/dsigma) and P_rej = "
            "exp(-sigma_n/sigma0)/(mu sigma0 sigma_n), starting from P_rej. Prints the yield "
            "frequency F at the given times (exact spectral solution, with an error estimate), "
            "optionally the correlation time tau(t_w), and writes the paper's Fig. 4 and the "
            "aging exponents."),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--dsigma", type=float, required=True,
                   help="mean tap force fluctuation dsigma (> 0), in the unit of sigma0; "
                        "the paper's Fig. 4 uses 0.05")
    p.add_argument("--sigma0", type=float, default=1.0,
                   help="mean normal force of the rejuvenated distribution (> 0)")
    p.add_argument("--mu", type=float, default=1.0, help="friction coefficient (> 0)")
    p.add_argument("--clock", choices=("continuous", "taps"), default="continuous",
                   help="the paper's continuous time, or one discrete map per tap "
                        "(F[n] = fraction yielding at tap n + 1)")
    p.add_argument("--times", default="1,10,100,1000,10000",
                   help="comma-separated increasing times >= 0 (whole taps with --clock taps)")
    p.add_argument("--tau", action="store_true",
                   help="also give tau(t_w) at the same times (delay at which the fraction "
                        "of contacts not yielded since t_w falls to --level)")
    p.add_argument("--level", type=float, default=0.9,
                   help="not-yielded fraction that defines tau (0 < level < 1)")
    p.add_argument("--nodes", type=int, default=8,
                   help="Gauss nodes per quadrature panel (accuracy; 8 gives ~1e-8)")
    p.add_argument("--rtol", type=float, default=1e-6,
                   help="relative accuracy above which a warning is printed")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object {clock, t, F, error_estimate, ...}")
    p.add_argument("--out", type=Path, default=None,
                   help="also write the JSON object to this file (atomically)")
    p.add_argument("--h5", type=Path, default=None, metavar="FILE",
                   help="also write t, F, its error estimate (and tau) to the HDF5 group "
                        "/trap_model of FILE, each with its unit")
    p.add_argument("--figure", type=Path, default=None, metavar="DIR",
                   help="write DIR/trap_fig4.png (normal and tangential distributions at "
                        "t_w = 1..1e4), DIR/trap_exponents.png (1/F, tau and local exponents, "
                        "both clocks) and DIR/trap_exponents.json")
    p.set_defaults(func=run)


def _parse_times(text: str) -> list[float]:
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise InputError("--times", text, "comma-separated numbers, e.g. 1,10,100") from None


def run(args: argparse.Namespace) -> int:
    """Run ``taplab model``; returns the exit code."""
    import warnings

    from taplab.analysis.trap import forms as trap_forms
    from taplab.analysis.trap.model import AccuracyWarning, TrapModel
    from taplab.workflow import store

    times = _parse_times(args.times)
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
    for m in messages:
        print(f"taplab model: warning: {m}", file=sys.stderr)
    if args.out is not None:
        store.write_json_atomic(args.out, out)
    if args.h5 is not None:
        _write_h5(args.h5, out)
    if args.json:
        print(json.dumps(_finite(out)))
    else:
        _print_table(out)
    return 0


def _figures(args: argparse.Namespace, out: dict) -> dict:
    from taplab.analysis.trap import figures as trap_figures
    from taplab.workflow import store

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


def _finite(obj):
    """JSON has no inf or NaN (an unreachable tau is inf): write them as null."""
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_finite(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _write_h5(path: Path, out: dict) -> None:
    import h5py
    from taplab.workflow import store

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


def _print_table(out: dict) -> None:
    print(f"trap model, {out['forms']} forms: dsigma = {out['dsigma']:g}, sigma0 = "
          f"{out['sigma0']:g}, mu = {out['mu']:g}, x = {out['x']:g} ({out['regime']}); "
          f"clock = {out['clock']}")
    head = f"{'t':>12} {'F':>14} {'rel. error':>11}" + (f" {'tau':>14}" if "tau" in out else "")
    print(head)
    for i, t in enumerate(out["t"]):
        row = f"{t:12g} {out['F'][i]:14.8g} {out['error_estimate'][i]:11.1e}"
        if "tau" in out:
            row += f" {out['tau'][i]:14.8g}"
        print(row)
    print(f"first tap exact: {out['F_first_tap_exact']:.10g}")
    for k, v in out.get("figures", {}).items():
        print(f"{k}: {v}")
