"""``taplab contacts``: per-snapshot contact statistics of any LIGGGHTS pair or wall dump.

The command parses its options and prints; what it computes is
:class:`taplab.analysis.pipeline.contact_survey.Survey`.
"""

from __future__ import annotations

import json
import sys

from taplab.analysis.contacts import COULOMB_TOLERANCE, Material
from taplab.analysis.pipeline.contact_survey import Survey, SurveyOptions
from taplab.workflow.dumps import parse_keywords
from taplab.workflow.errors import InputError
from taplab.workflow.store import jsonable

HELP = "summarise the contacts of LIGGGHTS pair/wall dumps, snapshot by snapshot"

#: Columns printed by the table view, in order, with their format.
TABLE = (("index", "{:>5d}"), ("timestep", "{:>10d}"), ("kind", "{:>9s}"),
         ("n_contacts", "{:>8d}"), ("mean_fn", "{:>11.4g}"), ("coordination", "{:>6.3f}"),
         ("coordination_no_rattlers", "{:>6.3f}"), ("fraction_at_coulomb_limit", "{:>8.4f}"),
         ("fraction_at_coulomb_limit_raw_ratio", "{:>8.4f}"), ("tail_beta", "{:>6.3f}"),
         ("radius_source", "{:>12s}"))
HEAD = ("snap", "timestep", "kind", "contacts", "<f_n> [N]", "Z", "Z_nr", "at_mu", "raw_mu",
        "beta", "R*")


def register(subparsers) -> None:
    """Add the ``contacts`` subcommand."""
    p = subparsers.add_parser(
        "contacts", help=HELP,
        description=(
            "Read LIGGGHTS `dump local` files of compute pair/gran/local or wall/gran/local "
            "and print, for each snapshot, the number of contacts, the mean normal force, the "
            "coordination number (with and without rattlers), the fraction of contacts at the "
            "Coulomb limit (decided from the tangential spring k_t |history| <= mu F_n, not "
            "from the raw force ratio, which the tangential dashpot inflates) and the decay "
            "rate of the exponential tail of P(f_n/<f_n>). The dump may hold any of the "
            "compute's columns in any order: its header (c_ID[k]) says which. The material "
            "flags are needed because a dump does not carry them. Files may be gzipped (.gz). "
            "Warnings go to stderr; bad input exits with 2."))
    p.add_argument("files", nargs="+", metavar="FILE",
                   help="dump local files (plain or .gz), pair or wall contacts (see --kind); "
                        "several give one table with a file column")
    p.add_argument("--columns", default="pos,id,force,force_normal,force_tangential,history,delta",
                   help="keywords of the compute that wrote the files, comma separated, in any "
                        "order (LIGGGHTS writes them in its own fixed order; a compute given "
                        "no keyword has pos,vel,id,force,torque,history,contactArea); the "
                        "statistics need force_normal, force_tangential, history, delta, id "
                        "and pos or --atoms (default: %(default)s)")
    p.add_argument("--wall-columns", default=None, metavar="KEYWORDS",
                   help="keywords of the wall compute of --walls (default: --columns)")
    p.add_argument("--history-size", type=int, default=3,
                   help="values per contact of the history keyword: 3 for tangential history; "
                        "more with rolling friction or cohesion models; 0 infers it from a "
                        "dump that holds every column of the compute; default 3")
    p.add_argument("--kind", choices=("auto", "pair", "wall"), default="auto",
                   help="pair/gran/local or wall/gran/local dumps; auto tells them apart from "
                        "their id columns (default auto)")
    p.add_argument("--walls", action="append", default=[], metavar="FILE",
                   help="a wall dump of the same states as the pair FILEs: its snapshots join "
                        "the pair snapshots of the same time step, so that beads held by a "
                        "wall are no rattlers (may be given more than once)")
    p.add_argument("--friction", type=float, required=True,
                   help="Coulomb friction coefficient mu of the contacts (> 0)")
    p.add_argument("--youngs-modulus", type=float, required=True,
                   help="Young's modulus E of the beads, Pa (> 0), as given to LIGGGHTS")
    p.add_argument("--poisson", type=float, required=True,
                   help="Poisson ratio nu of the beads (-1 < nu < 0.5)")
    p.add_argument("--atoms", default=None, metavar="FILE",
                   help="a `dump custom` file with id and radius (or diameter) columns, for "
                        "exact radii and the particle count; its snapshots are matched to the "
                        "contacts by time step. Without it, R* comes from contactArea, "
                        "contactPoint or the contact network when the dump allows, else from "
                        "(|x_j - x_i| + delta)/4 with a warning, and only touching particles "
                        "are counted")
    p.add_argument("--atoms-any-step", action="store_true",
                   help="radii never change in the run: a contact snapshot without an atoms "
                        "snapshot at its time step takes the latest one before it")
    p.add_argument("--n-particles", type=int, default=None,
                   help="number of particles in the pack, for the coordination number")
    p.add_argument("--coulomb-tolerance", type=float, default=None,
                   help="a contact is at the Coulomb limit when k_t |history| / (mu F_n) >= 1 - "
                        "this (default 1e-3)")
    p.add_argument("--strict", action="store_true",
                   help="a file that ends inside a snapshot is an error (default: the complete "
                        "snapshots are used and a warning names the incomplete one)")
    p.add_argument("--no-check", action="store_true",
                   help="report failed data checks (history not perpendicular to the normal "
                        "force; contacts at rest whose F_n is not k_n delta of the material "
                        "given; the spring k_t |history| on the wrong side of the cap mu F_n "
                        "that LIGGGHTS applied; contacts sliding at another friction) as "
                        "warnings instead of errors. The checks refuse only what the data "
                        "prove: the normal dashpot of a moving pack is no error")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with the files, the warnings and a list of "
                        "snapshots instead of a table")
    p.set_defaults(func=run)


def _options(args) -> SurveyOptions:
    if args.history_size < 0:
        raise InputError("--history-size", args.history_size, ">= 0 (0 infers it)")
    if args.n_particles is not None and args.n_particles < 1:
        raise InputError("--n-particles", args.n_particles, ">= 1")
    tol = COULOMB_TOLERANCE if args.coulomb_tolerance is None else args.coulomb_tolerance
    if not 0 < tol < 1:
        raise InputError("--coulomb-tolerance", args.coulomb_tolerance, "between 0 and 1")
    try:
        material = Material(args.youngs_modulus, args.poisson, args.friction)
    except InputError as exc:
        flag = {"youngs_modulus": "--youngs-modulus", "poisson_ratio": "--poisson",
                "friction": "--friction"}[exc.field]
        raise InputError(flag, exc.value, exc.allowed) from None
    return SurveyOptions(
        material=material,
        keywords=parse_keywords(args.columns, "--columns"),
        wall_keywords=(parse_keywords(args.wall_columns, "--wall-columns")
                       if args.wall_columns else None),
        history_size=args.history_size or None, kind=args.kind, walls=tuple(args.walls),
        atoms=args.atoms, atoms_any_step=args.atoms_any_step, n_particles=args.n_particles,
        tolerance=tol, strict=args.strict, checks=not args.no_check)


def run(args) -> int:
    """Entry point of ``taplab contacts``."""
    survey = Survey(args.files, _options(args),
                    warn=lambda text: print(f"taplab contacts: warning: {text}",
                                            file=sys.stderr))
    survey.validate()
    if args.json:
        rows = list(survey)
        json.dump({"material": {"youngs_modulus_pa": args.youngs_modulus,
                                "poisson_ratio": args.poisson, "friction": args.friction},
                   "files": [i.as_dict() for i in survey.infos],
                   "warnings": survey.warnings,
                   "snapshots": jsonable(rows)}, sys.stdout, indent=2)
        sys.stdout.write("\n")
        return 0
    width = max(len("file"), *(len(f) for f in args.files))
    printed = False
    for row in survey:
        if not printed:
            print(f"{'file':<{width}} " + " ".join(
                f"{h:>{_width(fmt)}}" for h, (_, fmt) in zip(HEAD, TABLE, strict=True)))
            printed = True
        print(f"{row['file']:<{width}} " + " ".join(_cell(fmt, row.get(key))
                                                   for key, fmt in TABLE), flush=True)
    if not printed:
        print("no snapshots", file=sys.stderr)
    return 0


def _width(fmt: str) -> int:
    return len(fmt.format("" if "s}" in fmt else 0 if "d}" in fmt else 0.0))


def _cell(fmt: str, value) -> str:
    width = _width(fmt)
    if value is None or (isinstance(value, float) and value != value):
        return f"{'nan':>{width}}"
    if "s}" in fmt:
        return fmt.format(str(value))
    return fmt.format(int(value) if "d}" in fmt else float(value))
