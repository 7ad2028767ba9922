"""``taplab model``: the mean-field trap model's yield frequency, Fig. 4 and aging exponents.

The work is :func:`taplab.analysis.pipeline.model.solve_model`; this module parses the
options and prints.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from taplab.analysis.pipeline.model import ModelOptions, finite, solve_model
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
    opts = ModelOptions(dsigma=args.dsigma, sigma0=args.sigma0, mu=args.mu, clock=args.clock,
                        times=_parse_times(args.times), tau=args.tau, level=args.level,
                        nodes=args.nodes, rtol=args.rtol, out=args.out, h5=args.h5,
                        figure=args.figure)
    out = solve_model(opts)
    for m in out["warnings"]:
        print(f"taplab model: warning: {m}", file=sys.stderr)
    if args.json:
        print(json.dumps(finite(out)))
    else:
        _print_table(out)
    return 0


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
