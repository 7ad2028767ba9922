"""The ``taplab`` console command.

Each subcommand lives in its own module exposing ``register(subparsers)``; the module adds its
parser and sets ``func`` to a callable ``(args) -> int``. Heavy third-party imports (pyvista,
matplotlib, h5py, scipy) happen inside the library functions so that ``taplab --help`` stays
fast.

The analysis commands are named here by string: the one place where workflow refers to
analysis, so that workflow's modules import nothing of it. A listed module that cannot be
imported is an error, never a command silently missing from ``taplab --help``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version

from taplab.workflow.errors import TaplabError

#: Command modules in the order ``taplab --help`` lists them.
COMMANDS: tuple[str, ...] = (
    "taplab.workflow.cmd_run",
    "taplab.workflow.cmd_deck",
    "taplab.workflow.cmd_protocols",
    "taplab.analysis.cmd_analyze",
    "taplab.analysis.cmd_contacts",
    "taplab.analysis.cmd_model",
    "taplab.analysis.cmd_fit",
    "taplab.analysis.cmd_render",
    "taplab.analysis.cmd_report",
    "taplab.analysis.cmd_campaign",
)


class _Parser(argparse.ArgumentParser):
    """argparse exits with 2 on bad options already; keep the message short."""


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every subcommand of :data:`COMMANDS` registered.

    Raises
    ------
    ImportError
        When a listed command module does not exist (or fails to import).
    """
    parser = _Parser(
        prog="taplab",
        description=(
            "In-silico tapping of a water-saturated glass-bead pile with LIGGGHTS "
            "(Kabla & Debregeas, PRL 92, 035501, 2004) and the mean-field contact trap model."
        ),
    )
    try:
        ver = version("taplab")
    except PackageNotFoundError:  # pragma: no cover - running from a bare checkout
        ver = "unknown"
    parser.add_argument("--version", action="version", version=f"taplab {ver}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for modname in COMMANDS:
        try:
            mod = importlib.import_module(modname)
        except ModuleNotFoundError as exc:
            if exc.name == modname:
                raise ImportError(f"taplab command module {modname} is listed in "
                                  "taplab.workflow.cli.COMMANDS but does not exist") from exc
            raise
        mod.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``taplab`` command; returns the process exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed usage and the offending option
        return exc.code if isinstance(exc.code, int) else 2
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except TaplabError as exc:
        print(f"taplab {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except BrokenPipeError:  # output piped into head & co.
        return 0
    except OSError as exc:
        # a path given on the command line that cannot be read or written (a directory
        # for a file, a full disk, no permission): name it, no traceback
        where = f": {exc.filename}" if exc.filename else ""
        print(f"taplab {args.command}: error: {exc.strerror or exc}{where}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"taplab {args.command}: interrupted; finished stages are kept", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
