"""The report pages as a reader's browser shows them: Debian's chromium, headless, 1400 px wide.

Each page must decode every image, log no console error and stick out of its column nowhere
(every ``<details>`` closed, then opened): tests/browser.py drives chromium over the DevTools
protocol. Without chromium these tests skip, except in CI (``CI`` set), where they fail.
"""

from __future__ import annotations

import base64
import shutil
from pathlib import Path

import h5py
import pytest
from browser import PageCheck, check_page
from report_pages import dress_run, png
from taplab.analysis.pipeline import report
from taplab.workflow import store

pytestmark = pytest.mark.browser

WIDTH = 1400


def _assert_reads_well(page: Path, chromium_bin: str, images: int) -> PageCheck:
    check = check_page(page, WIDTH, exe=chromium_bin)
    assert check.n_images == images, "every embedded figure is an <img> of the page"
    assert check.bad_images == [], "images that do not decode"
    assert check.console_errors == []
    assert check.overflow_closed == [], "sticks out of the column (details closed)"
    assert check.overflow_opened == [], "sticks out of the column (details open)"
    assert check.scroll_width <= check.client_width == WIDTH
    return check


def test_run_page_reads_well_at_1400_px(tmp_path: Path, chromium_bin: str) -> None:
    root = dress_run(tmp_path / "run")
    page = report.write_report(root, scenes=False)
    n = len(list(report.embedded_images(page.read_text())))
    check = _assert_reads_well(page, chromium_bin, n)
    assert check.n_details >= 5  # run.h5, stages, taps, params, summary, fit
    assert check.title == "taplab run run"


def test_pages_without_fit_and_of_a_sweep_read_well(tmp_path: Path, chromium_bin: str) -> None:
    sweep = tmp_path / "sweep"
    for label in ("taps=5", "taps=40"):
        dress_run(sweep / label, with_fit=label == "taps=5")
    png(sweep / "figures" / "fit_exponents.png", (1173, 455))
    store.write_json_atomic(sweep / "fit.json", {"members": [], "not_fitted": [
        {"label": "taps=40", "message": "run.kept_rest_states = 3 is not allowed; " * 8}]})
    page = report.write_report(sweep, scenes=False)
    _assert_reads_well(page, chromium_bin, 1)
    member = sweep / "taps=40" / "report.html"
    _assert_reads_well(member, chromium_bin,
                       len(list(report.embedded_images(member.read_text()))))


def test_the_check_sees_a_broken_image_and_a_page_too_wide(tmp_path: Path,
                                                           chromium_bin: str) -> None:
    """The browser check itself: it must fail the faults it is there to find."""
    bad = base64.b64encode(b"\x89PNG\r\n\x1a\n not a png").decode()
    page = tmp_path / "bad.html"
    page.write_text(
        '<!DOCTYPE html><html><head><meta charset="utf-8"><title>bad</title></head>'
        '<body style="max-width: 40em"><p>fine</p>'
        f'<img alt="broken" src="data:image/png;base64,{bad}">'
        '<table><tr><td style="white-space: nowrap">' + "wide " * 400 + "</td></tr></table>"
        '<details><summary>more</summary><pre>' + "x" * 3000 + "</pre></details>"
        '<img alt="missing" src="no-such-file.png"></body></html>')
    check = check_page(page, WIDTH, exe=chromium_bin)
    assert check.bad_images == ["broken", "missing"]
    assert any("no-such-file.png" in e for e in check.console_errors)
    assert any(e.startswith("table") for e in check.overflow_closed)
    assert any(e.startswith("text in pre") for e in check.overflow_opened)
    assert not any("pre" in e for e in check.overflow_closed)  # folded away: not shown
    assert check.scroll_width > WIDTH


@pytest.mark.liggghts
@pytest.mark.slow
def test_report_of_the_tiny_run_reads_well(tiny_run: Path, tmp_path: Path,
                                           chromium_bin: str) -> None:
    """The shipped tiny protocol analysed and reported, then opened in chromium."""
    from taplab.workflow.cli import main

    run = tmp_path / "tiny"
    shutil.copytree(tiny_run, run, symlinks=True)
    assert main(["analyze", str(run)]) == 0
    # As make demo's compaction and reset do (keep_contacts), keep the first and the last
    # state without their contacts: the scenes must show the last state that has them.
    with h5py.File(run / "run.h5", "r") as h5:
        kept = sorted(int(k) for k in h5["states"])
        links = [h5["states"].get(f"{t:06d}", getlink=True) for t in (kept[0], kept[-1])]
    for link in links:
        with h5py.File(run / link.filename, "a") as seg:
            for group in ("pairs", "walls"):
                del seg[link.path][group]
    assert main(["report", str(run)]) == 0  # tiny keeps too few states for taplab fit
    text = (run / "report.html").read_text()
    assert "not rendered" not in text and "not measured" in text
    assert f"scenes/forces_{kept[-2]:06d}.png" in text
    assert "the fit needs &gt;= 6" in text
    _assert_reads_well(run / "report.html", chromium_bin,
                       len(list(report.embedded_images(text))))
