"""The at-rest control of fit.json, on tap records built here (the real runs' quiet flags are
checked against the deck's own relaxation in tests/test_run_tiny.py)."""

from __future__ import annotations

from taplab.analysis.rest_checks import MAX_NOT_QUIET, rest_block


def _taps(null_quiet: list[bool], probe_quiet: list[bool]) -> list[dict]:
    kinds = [("null", q) for q in null_quiet] + [("gentle", q) for q in probe_quiet]
    return [{"index": i + 1, "stage": k, "quiet": q} for i, (k, q) in enumerate(kinds)]


def test_a_pack_at_rest_passes_and_a_restless_one_is_named():
    n = 100
    limit = int(MAX_NOT_QUIET * n)
    block, messages = rest_block(_taps([False, True], [False] * limit + [True] * (n - limit)),
                                 "gentle")
    assert block["at_rest"] is True and messages == []
    assert block["probe_taps"] == n and block["probe_taps_not_quiet"] == limit
    assert block["null_taps_not_quiet"] == 1 and block["control_quiet"] is True

    block, messages = rest_block(_taps([True], [False] * (limit + 1) + [True] * (n - limit - 1)),
                                 "gentle")
    assert block["at_rest"] is False and len(messages) == 1
    assert f"{limit + 1} of its {n} gentle taps" in messages[0]


def test_a_control_tap_ended_by_the_cap_fails_and_old_records_say_unknown():
    block, messages = rest_block(_taps([True, False], [True] * 10), "gentle")
    assert block["at_rest"] is False and block["control_quiet"] is False
    assert len(messages) == 1 and "null-tap control" in messages[0]
    old = [{k: v for k, v in t.items() if k != "quiet"} for t in _taps([True], [True] * 3)]
    block, messages = rest_block(old, "gentle")
    assert block["at_rest"] is None and messages == []
    assert rest_block([], "gentle")[0]["at_rest"] is None
