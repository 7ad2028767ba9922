"""``taplab contacts``: per-snapshot contact statistics of any LIGGGHTS pair or wall dump."""

from __future__ import annotations

import os

from taplab.workflow.errors import InputError

HELP = "summarise the contacts of LIGGGHTS pair/wall dumps, snapshot by snapshot"

#: Columns printed by the table view, in order, with their format.
TABLE = (("index", "{:>5d}"), ("timestep", "{:>10d}"), ("n_contacts", "{:>8d}"),
         ("mean_fn", "{:>11.4g}"), ("coordination", "{:>6.3f}"),
         ("coordination_no_rattlers", "{:>6.3f}"), ("fraction_at_coulomb_limit", "{:>8.4f}"),
         ("fraction_at_coulomb_limit_raw_ratio", "{:>8.4f}"), ("tail_beta", "{:>6.3f}"))
HEAD = ("snap", "timestep", "contacts", "<f_n> [N]", "Z", "Z_nr", "at_mu", "raw_mu", "beta")


def register(subparsers) -> None:
    """Add the ``contacts`` subcommand."""
    p = subparsers.add_parser(
        "contacts", help=HELP,
        description=(
            "Read LIGGGHTS `dump local` files of compute pair/gran/local (or wall/gran/local) "
            "and print, for each snapshot, the number of contacts, the mean normal force, the "
            "coordination number (with and without rattlers), the fraction of contacts at the "
            "Coulomb limit (decided from the tangential spring k_t |history| <= mu F_n, not "
            "from the raw force ratio, which the tangential dashpot inflates) and the decay "
            "rate of the exponential tail of P(f_n/<f_n>). The material flags are needed "
            "because a dump does not carry them. Files may be gzipped (.gz)."))
    p.add_argument("files", nargs="+", metavar="FILE", help="dump local files (plain or .gz)")
    p.add_argument("--columns", default="pos,id,force,force_normal,force_tangential,history,delta",
                   help="keywords of the compute that wrote the files, comma separated, in any "
                        "order (LIGGGHTS writes them in its own fixed order); must include "
                        "force_normal, history and delta (default: %(default)s)")
    p.add_argument("--history-size", type=int, default=3,
                   help="values per contact of the history keyword: 3 for tangential history; "
                        "more with rolling friction or cohesion models; 0 infers it from the "
                        "column count (which then checks nothing else); default 3")
    p.add_argument("--kind", choices=("pair", "wall"), default="pair",
                   help="pair/gran/local or wall/gran/local dump (default pair)")
    p.add_argument("--friction", type=float, required=True,
                   help="Coulomb friction coefficient mu of the contacts (> 0)")
    p.add_argument("--youngs-modulus", type=float, required=True,
                   help="Young's modulus E of the beads, Pa (> 0), as given to LIGGGHTS")
    p.add_argument("--poisson", type=float, required=True,
                   help="Poisson ratio nu of the beads (-1 < nu < 0.5)")
    p.add_argument("--atoms", default=None, metavar="FILE",
                   help="a `dump custom` file with id and radius columns (its first snapshot) "
                        "for exact radii and the particle count; without it R* = (r_i+r_j)/4 "
                        "from the contact geometry and only touching particles are counted")
    p.add_argument("--n-particles", type=int, default=None,
                   help="number of particles in the pack, for the coordination number")
    p.add_argument("--coulomb-tolerance", type=float, default=None,
                   help="a contact is at the Coulomb limit when k_t |history| / (mu F_n) >= 1 - "
                        "this (default 1e-3)")
    p.add_argument("--json", action="store_true",
                   help="print one JSON object with a list of snapshots instead of a table")
    p.set_defaults(func=run)


def _check(args) -> None:
    if not args.friction > 0:
        raise InputError("--friction", args.friction, "> 0")
    if not args.youngs_modulus > 0:
        raise InputError("--youngs-modulus", args.youngs_modulus, "> 0 Pa")
    if not -1.0 < args.poisson < 0.5:
        raise InputError("--poisson", args.poisson, "-1 < nu < 0.5")
    if args.history_size < 0:
        raise InputError("--history-size", args.history_size, ">= 0 (0 infers it)")
    if args.n_particles is not None and args.n_particles < 1:
        raise InputError("--n-particles", args.n_particles, ">= 1")
    if args.coulomb_tolerance is not None and not 0 < args.coulomb_tolerance < 1:
        raise InputError("--coulomb-tolerance", args.coulomb_tolerance, "between 0 and 1")
    for f in list(args.files) + ([args.atoms] if args.atoms else []):
        if not os.path.isfile(f):
            raise InputError("FILE", f, "an existing dump file")
    keys = [k.strip() for k in args.columns.split(",") if k.strip()]
    need = {"force_normal", "history", "delta"}
    if not need <= set(keys):
        raise InputError("--columns", args.columns, "a keyword list including "
                         + ", ".join(sorted(need)))
    if args.kind == "pair" and "id" not in keys:
        raise InputError("--columns", args.columns, "a keyword list including id")
    args.keywords = tuple(keys)


def summarise(path: str, keywords, kind: str, material, radius_of=None, particle_ids=None,
              n_particles: int | None = None, tolerance: float | None = None,
              history_size: int | None = 3):
    """Yield one summary dict per snapshot of a pair or wall dump."""
    import numpy as np
    from taplab.analysis import contacts as C
    from taplab.workflow.dumps import iter_local

    tol = C.COULOMB_TOLERANCE if tolerance is None else tolerance
    for snap in iter_local(path, keywords, kind, history_size):
        cols = snap.columns
        if kind == "pair":
            forces = C.contact_forces(material, pairs=cols, radius_of=radius_of, box=snap.box)
            pair_ids = (cols["id_i"], cols["id_j"])
            wall_ids = None
        else:
            forces = C.contact_forces(material, walls=cols, radius_of=radius_of)
            pair_ids = (np.empty(0, np.int64), np.empty(0, np.int64))
            wall_ids = cols.get("id_particle")
        stats = C.rest_state_stats(forces, pair_ids, wall_ids, particle_ids, tol)
        out = {"file": path, "index": snap.index, "timestep": snap.timestep}
        out.update(stats.summary())
        if n_particles is not None and particle_ids is None:
            n_c = stats.n_contacts
            out["coordination"] = (2 * n_c if kind == "pair" else n_c) / n_particles
            out["n_particles"] = n_particles
        yield out


def run(args) -> int:
    """Entry point of ``taplab contacts``."""
    import json
    import sys

    from taplab.analysis.contacts import Material
    from taplab.workflow.dumps import read_custom

    _check(args)
    material = Material(args.youngs_modulus, args.poisson, args.friction)
    radius_of = particle_ids = None
    if args.atoms:
        atoms = read_custom(args.atoms, index=0)
        if "id" not in atoms or "radius" not in atoms:
            raise InputError("--atoms", args.atoms, "a dump custom file with id and radius")
        radius_of = dict(zip(atoms["id"].tolist(), atoms["radius"].tolist(), strict=True))
        particle_ids = atoms["id"]
    rows = []
    for path in args.files:
        for row in summarise(path, args.keywords, args.kind, material, radius_of, particle_ids,
                             args.n_particles, args.coulomb_tolerance,
                             args.history_size or None):
            if args.json:
                rows.append(row)
            else:
                if not rows:
                    print(" ".join(f"{h:>{_width(fmt)}}"
                                   for h, (_, fmt) in zip(HEAD, TABLE, strict=True)))
                rows.append(row)
                print(" ".join(_cell(fmt, row.get(key)) for key, fmt in TABLE))
    if args.json:
        from taplab.workflow.store import _jsonable

        json.dump({"material": {"youngs_modulus_pa": args.youngs_modulus,
                                "poisson_ratio": args.poisson, "friction": args.friction},
                   "snapshots": _jsonable(rows)}, sys.stdout, indent=2)
        sys.stdout.write("\n")
    return 0


def _width(fmt: str) -> int:
    return len(fmt.format(0 if "d}" in fmt else 0.0))


def _cell(fmt: str, value) -> str:
    width = _width(fmt)
    if value is None or (isinstance(value, float) and value != value):
        return f"{'nan':>{width}}"
    return fmt.format(int(value) if "d}" in fmt else float(value))
