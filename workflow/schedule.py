"""Observation schedules: which rest states of a tap stage are kept (dumped and stored).

A schedule is written as a string:

``"all"``          every tap
``"none"``         no tap
``"last"``         the last tap of the stage
``"every:K"``      taps K, 2K, 3K, ... and the last
``"log:N"``        about N taps per decade, log-spaced from 1 to the last
``"list:1,2,10"``  exactly these taps (1-based, within the stage)

Append ``"+pairs"`` to also keep the tap before each kept one, so that the yield fraction of
that tap (which needs the rest states before and after it) can be measured.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from taplab.workflow.errors import InputError

if TYPE_CHECKING:
    from taplab.workflow.protocol import TapStage


def parse(text: str, n_taps: int, field: str = "schedule", source: str | None = None) -> list[int]:
    """Return the sorted 1-based tap numbers (within a stage of ``n_taps``) that are kept.

    Parameters
    ----------
    text
        The schedule string (see the module docstring).
    n_taps
        Number of taps in the stage (the largest possible tap number).
    field
        Dotted field name for error messages.
    source
        File name for error messages.
    """
    allowed = "'all', 'none', 'last', 'every:K', 'log:N' or 'list:a,b,...', optionally '+pairs'"
    if not isinstance(text, str):
        raise InputError(field, text, allowed, source)
    body, pairs = (text[:-6], True) if text.endswith("+pairs") else (text, False)
    kind, _, arg = body.partition(":")
    taps: set[int]
    try:
        if kind == "all" and not arg:
            taps = set(range(1, n_taps + 1))
        elif kind == "none" and not arg:
            taps = set()
        elif kind == "last" and not arg:
            taps = {n_taps} if n_taps else set()
        elif kind == "every":
            k = int(arg)
            if k < 1:
                raise ValueError
            taps = set(range(k, n_taps + 1, k)) | ({n_taps} if n_taps else set())
        elif kind == "log":
            n = float(arg)
            if not (n > 0 and math.isfinite(n)):
                raise ValueError
            taps = set()
            if n_taps:
                m = max(2, math.ceil(n * math.log10(max(n_taps, 2))) + 1)
                if m - 1 >= n_taps * math.log(max(n_taps, 2)):
                    # points closer than one tap everywhere (their spacing is at most
                    # n_taps ln(n_taps) / (m - 1)): every tap, without a loop of m steps
                    taps = set(range(1, n_taps + 1))
                for i in range(m if not taps else 0):
                    taps.add(round(10 ** (math.log10(n_taps) * i / (m - 1))))
                taps |= {1, n_taps}
        elif kind == "list":
            taps = {int(v) for v in arg.split(",") if v.strip()}
            bad = [t for t in taps if not 1 <= t <= n_taps]
            if bad:
                raise InputError(field, text, f"taps within 1..{n_taps}", source)
        else:
            raise ValueError
    except ValueError:
        raise InputError(field, text, allowed, source) from None
    if pairs:
        taps |= {t - 1 for t in taps if t > 1}
    return sorted(t for t in taps if 1 <= t <= n_taps)


def segment_kept(stage: TapStage, taps_done: int, first: int, last: int
                 ) -> tuple[list[int], list[int]]:
    """The global taps whose particle and contact states a segment keeps.

    The segment runs the stage's taps ``first..last`` (1-based within the stage), after
    ``taps_done`` taps of the protocol. Beyond the stage's schedules, its last state is always
    kept (it carries phi for a compaction's test and the stage's end state that a '+pairs'
    schedule of the next stage needs), and so are its contacts when it ends the stage or the
    stage may stop there (a compaction to a target, a rest until quiet). The runner, the
    decks ``taplab deck`` shows and the ledger's decks digest all take it from here.
    """
    ga, gb = taps_done + first, taps_done + last
    kept_p = {taps_done + t for t in stage.kept("particles")}
    kept_c = {taps_done + t for t in stage.kept("contacts")}
    particles = sorted({t for t in kept_p if ga <= t <= gb} | {gb})
    ends = last == stage.taps or stage.stops_early
    contacts = sorted({t for t in kept_c if ga <= t <= gb} | ({gb} if ends else set()))
    return particles, contacts
