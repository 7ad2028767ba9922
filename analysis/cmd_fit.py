"""``taplab fit RUN``: synthetic MSDWS, aging exponents, compaction laws and the trap model.

The work is :func:`taplab.analysis.pipeline.fit.fit_run` (one run),
:func:`taplab.analysis.pipeline.fit_replicas.fit_replica_set` (a replica set) and
:func:`taplab.analysis.pipeline.fit_sweep.fit_sweep` (a sweep, whose members are runs or
replica sets); this module parses the options and prints.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from taplab.analysis.dws import DEFAULT_L_OVER_LSTAR, HENE_WAVELENGTH, WATER_INDEX
from taplab.analysis.pipeline.fit import FitOptions, describe, fit_run
from taplab.analysis.pipeline.fit_replicas import describe_replica_set, fit_replica_set
from taplab.analysis.pipeline.fit_sweep import describe_sweep, fit_sweep
from taplab.workflow import replicas, sweeps

HELP = "synthetic MSDWS g(t_w, t), tau(t_w), alpha, beta, compaction and trap-model fits"


def register(subparsers) -> None:
    """Add the ``fit`` subcommand."""
    p = subparsers.add_parser(
        "fit", help=HELP, description=(
            "Compute the two-time speckle correlation g(t_w, t) of the kept rest states of the "
            "probing (gentle) stage through the transmission-DWS slab formula, fit "
            "exp(-(t/tau)^alpha) per t_w and tau ~ t_w^beta, fit the compaction curve with "
            "Knight's inverse-logarithmic law and a stretched exponential, and confront the "
            "DEM's yield fraction with the trap model. Writes RUN/fit.json and "
            "RUN/figures/fit_*.png."),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("run", type=Path, help="run directory (holds run.h5), or a sweep's "
                   "directory: every run in it is fitted and drawn in one tau(t_w) figure, "
                   "or a replica set (taplab run --replicas N): every replica is fitted and "
                   "SET/fit.json holds their means and pack-to-pack standard errors")
    p.add_argument("--stage", default=None,
                   help="name of the probing stage whose taps count as t_w; None picks the "
                        "stage of weakest tap amplitude that has kept rest states")
    p.add_argument("--wavelength", type=float, default=HENE_WAVELENGTH,
                   help="laser wavelength in vacuum [m] (He-Ne)")
    p.add_argument("--refractive-index", type=float, default=WATER_INDEX,
                   help="refractive index of the interstitial liquid (water)")
    p.add_argument("--L-over-lstar", dest="L_over_lstar", type=float,
                   default=DEFAULT_L_OVER_LSTAR,
                   help="cell thickness over transport mean free path (estimate for 45 um "
                        "glass in water through 2 mm: 8-15)")
    p.add_argument("--probe-height", type=float, default=1 / 3,
                   help="height of the probe slab centre over the pile height "
                        "(paper: 1 cm above the bottom of a 3 cm pile)")
    p.add_argument("--probe-thickness", type=float, default=6.0,
                   help="probe slab thickness [bead diameters]")
    p.add_argument("--wall-margin", type=float, default=2.0,
                   help="distance kept from non-periodic side walls [bead diameters]")
    p.add_argument("--period-x", type=float, default=None,
                   help="lateral box length along x [m]; None reads it from run.h5 or the "
                        "run parameters")
    p.add_argument("--periodic-y", action="store_true", default=None,
                   help="treat y as periodic too (no side-wall margin in y); None takes it "
                        "from the walls recorded in the run parameters")
    p.add_argument("--method", choices=("gaussian", "sinc"), default="gaussian",
                   help="displacements to X: k0^2 <dr^2> (gaussian) or the per-particle "
                        "isotropic phase factor (sinc, robust to a few large movers)")
    p.add_argument("--displacement-scale", default="1",
                   help="factor (> 0) on the DEM's relative displacements before DWS, "
                        "recorded in fit.json; 1 keeps the DEM's own (no rescaling by the "
                        "softened modulus: docs/aging-analysis.md)")
    p.add_argument("--clock", choices=("taps", "continuous"), default="taps",
                   help="time of the trap model: discrete taps or the paper's continuous time")
    p.add_argument("--fit-time-scale", action="store_true",
                   help="also fit the number of taps per model time unit")
    p.add_argument("--compare", type=Path, nargs="*", default=(),
                   help="other run directories (other phi_s) drawn in the tau(t_w) figure; "
                        "their fit.json must exist")
    p.add_argument("--no-figures", action="store_true", help="write fit.json only")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run ``taplab fit`` on one run or every member of a sweep; returns the exit code."""
    opts = FitOptions(
        stage=args.stage, wavelength=args.wavelength, refractive_index=args.refractive_index,
        L_over_lstar=args.L_over_lstar, probe_height=args.probe_height,
        probe_thickness=args.probe_thickness, wall_margin=args.wall_margin,
        period_x=args.period_x, periodic_y=args.periodic_y, method=args.method,
        displacement_scale=args.displacement_scale, clock=args.clock,
        fit_time_scale=args.fit_time_scale, compare=tuple(args.compare),
        figures=not args.no_figures)
    opts.scale()  # a bad --displacement-scale stops here, not once per member of a sweep
    if replicas.is_set(args.run):
        for line in describe_replica_set(fit_replica_set(args.run, opts, progress=print)):
            print(line)
        return 0
    if sweeps.replica_sets(args.run) or sweeps.members(args.run):
        out = fit_sweep(args.run, opts, progress=print)
        for line in describe_sweep(out):
            print(line)
        return 0
    for line in describe(fit_run(args.run, opts)):
        print(line)
    return 0
