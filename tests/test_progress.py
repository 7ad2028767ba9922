"""The tap counter: lines on a stream that is not a terminal, nothing when it is off."""

from __future__ import annotations

from taplab.workflow.progress import TapBar
from taplab.workflow.replicas import SetProgress


def test_without_a_terminal_notes_are_plain_lines_and_off_is_silent(capsys):
    bar = TapBar(10)  # pytest's stderr is not a terminal: no bar
    bar.update(3)
    bar.describe("01 compact")
    bar.write("stage 1: waiting")
    bar.close()
    assert capsys.readouterr().err.splitlines() == ["taplab: 01 compact",
                                                   "taplab: stage 1: waiting"]
    off = TapBar(10, enabled=False)
    off.update(1)
    off.describe("x")
    off.write("y")
    off.close()
    assert capsys.readouterr().err == ""


def test_a_set_writes_its_runs_notes_once_each(capsys):
    bar = SetProgress(4)
    bar.add(2)
    bar.note("replica=1: done")
    bar.close()
    assert capsys.readouterr().err == "taplab: replica=1: done\n"
