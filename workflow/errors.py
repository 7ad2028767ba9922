"""Errors that the command line turns into exit codes and one-paragraph messages.

Exit codes: 0 success, 1 a failed simulation, 2 bad input.
"""

from __future__ import annotations


class TaplabError(Exception):
    """Base of every error taplab reports to a user without a traceback."""

    exit_code = 1


class InputError(TaplabError, ValueError):
    """Bad input: names the field, the value given and what is allowed.

    Parameters
    ----------
    field
        Dotted path of the offending field, e.g. ``"vibration.amplitude_m"``.
    value
        The value that was given.
    allowed
        What would have been accepted, e.g. ``"> 0"`` or ``"one of sine, square"``.
    source
        Where the value came from (a file name), if known.
    """

    exit_code = 2

    def __init__(self, field: str, value: object, allowed: str, source: str | None = None):
        self.field = field
        self.value = value
        self.allowed = allowed
        self.source = source
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{field} = {value!r} is not allowed; expected {allowed}")


class ConfigError(TaplabError):
    """Bad input that is not one field (a missing binary, an unreadable file)."""

    exit_code = 2


class SimulationError(TaplabError):
    """A LIGGGHTS run failed; the message names the stage and tap and quotes its log."""

    exit_code = 1

    def __init__(self, message: str, stage: str | None = None, tap: int | None = None,
                 log_excerpt: str = "", log_path: str | None = None):
        self.stage = stage
        self.tap = tap
        self.log_excerpt = log_excerpt
        self.log_path = log_path
        where = []
        if stage is not None:
            where.append(f"stage {stage!r}")
        if tap is not None:
            where.append(f"tap {tap}")
        head = f"LIGGGHTS failed in {' at '.join(where)}: " if where else "LIGGGHTS failed: "
        text = head + message
        if log_path:
            text += f"\n  log: {log_path}"
        if log_excerpt:
            text += "\n  " + "\n  ".join(log_excerpt.rstrip().splitlines())
        super().__init__(text)


class DataError(TaplabError):
    """A file taplab reads is truncated or malformed: names the file, snapshot and line."""

    exit_code = 2
