"""One self-contained HTML page per run, sweep or set of replicas, leading with the result.

The page of a run reads, top to bottom:

1. **Result**: the headline table (:mod:`~taplab.analysis.pipeline.report_headline`): this
   run's yield fraction F, alpha, beta, tau at t_w = 10 and 100, the trap model's x, phi_s
   and the compaction by the gentle taps beside the paper's values and the trap model's;
   then the conditions (Gamma) and the run's scaling, then the controls.
2. **The paper's figures** for this run at the column's width: compaction (Fig. 1),
   g(t_w, t) (Fig. 2), tau(t_w) (Fig. 3), yield fraction and the trap model, force
   distributions (:mod:`~taplab.analysis.pipeline.report_figures`).
3. **Scenes** of the last kept state with pair contacts (rendered first when missing).
4. **Details**, folded away: run.h5's attributes, the stages and taps, the parameters (each
   shown once), summary.json and fit.json.

A sweep directory (``KEY=VALUE`` members, :mod:`taplab.workflow.sweeps`) or a set of replicas
(``replica=K`` members) gets one page too: its fit.json's rows, an aggregated headline when
fit.json holds ``K_mean`` / ``K_sem`` keys, its figures, and a section per member linking to
the member's own page. :func:`replica_sections` is where the replicas' own sections go.

Every PNG is embedded as base64 and the style sheet is inline: the page is one file, readable
without JavaScript. Everything on it is read from the directory; nothing is made up.
"""

from __future__ import annotations

import base64
import contextlib
import html
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from taplab.analysis import scenes as sc
from taplab.analysis.figures.report import compaction_overview
from taplab.analysis.pipeline import render as cr
from taplab.analysis.pipeline.report_data import ReportData, collect
from taplab.analysis.pipeline.report_figures import find_figures
from taplab.analysis.pipeline.report_headline import run_headline
from taplab.analysis.pipeline.report_html import (
    Detail,
    Page,
    Section,
    figure_sections,
    fmt,
    kv_html,
    mapping_html,
    records_html,
    render,
)
from taplab.analysis.pipeline.report_numbers import headline_html
from taplab.analysis.pipeline.report_sets import set_page
from taplab.analysis.pipeline.runview import RunView, has_contacts
from taplab.workflow import store, sweeps
from taplab.workflow.errors import TaplabError
from taplab.workflow.layout import H5, RunLayout
from taplab.workflow.rundata import RunData

REPORT_NAME = "report.html"
#: The compaction figure the report draws itself when no analysis drew one.
OVERVIEW_PNG = "report_compaction_overview.png"


# ------------------------------------------------------------------------------ scenes


def scene_tap(run: RunView) -> int | None:
    """The state the default scenes show: the last kept one with pair contacts."""
    for tap in reversed(run.taps()):
        if has_contacts(run, tap):
            return tap
    return None


def default_scenes(root: Path, size: tuple[int, int] = (800, 800),
                   only_missing: bool = True) -> tuple[list[Path], list[str]]:
    """Render the default scenes of the last kept state with contacts into ``RUN/figures/scenes``.

    The pile coloured by coordination number and the strong force network; the slid contacts
    when the contact analysis marked them or the state before has contacts too; the
    displacements when there is a kept state before it. Without any state kept with its
    contacts, the pile of the last state coloured by height. Returns the files written and
    notes on what was not drawn.
    """
    written: list[Path] = []
    notes: list[str] = []
    with RunView(root) as run:
        taps = run.taps()
        if not taps:
            return written, ["no kept state in run.h5: no scenes rendered"]
        tap = scene_tap(run)
        if tap is None:
            tap = taps[-1]
            wanted = [cr.RenderOptions("pile", "z", size=size)]
            notes.append("no kept state holds its pair contacts (keep_contacts): the force "
                         "network, the slid contacts and the coordination are not drawn")
        else:
            wanted = [cr.RenderOptions("pile", "coordination", size=size),
                      cr.RenderOptions("forces", size=size)]
            i = taps.index(tap)
            n_pairs = len(run.read(tap, "pairs", "id_i"))
            if (i > 0 and has_contacts(run, taps[i - 1])) or run.slid(tap, n_pairs) is not None:
                wanted.append(cr.RenderOptions("sliding", size=size))
            if i > 0:
                wanted.append(cr.RenderOptions("displacement", size=size))
        for opts in wanted:
            out = cr.default_png(run, tap, opts)
            if only_missing and out.is_file():
                continue
            try:
                cr.render_tap(run, tap, opts, out)
                written.append(out)
            except sc.RenderUnavailable as exc:
                notes.append(f"scenes not rendered: no off-screen OpenGL here ({exc})")
                break
            except (TaplabError, ValueError) as exc:
                notes.append(f"{opts.scene} scene not rendered: {exc}")
    return written, notes


# ------------------------------------------------------------------------------ sections


def _messages_html(messages: Iterable[Any]) -> str:
    items = "".join(f"<li>{html.escape(str(m))}</li>" for m in messages)
    return f"<ul>{items}</ul>" if items else ""


def run_details(data: ReportData) -> list[Detail]:
    """The folded-away blocks of a run's page."""
    out = []
    if data.run_attrs:
        out.append(Detail(f"Run ({H5} attributes)",
                          kv_html((k, fmt(v)) for k, v in data.run_attrs.items())))
    stages = data.params.get("stages")
    if isinstance(stages, list) and stages:
        out.append(Detail("Protocol stages", records_html(stages, keep=len(stages))))
    taps = data.summary.get("taps")
    if isinstance(taps, list) and taps:
        out.append(Detail(f"Taps ({len(taps)}, from summary.json)", records_html(taps)))
    if data.params:
        first = [k for k in ("name", "description", "run_hash", "scene", "stages", "inputs")
                 if k in data.params]
        ordered = {**{k: data.params[k] for k in first}, **data.params}
        out.append(Detail("Parameters (params.json)", mapping_html(ordered, skip=("stages",))))
    if data.summary:
        out.append(Detail("Summary numbers (summary.json)",
                          mapping_html(data.summary, skip=("taps", "stages"))))
    if data.fit:
        msgs = data.fit.get("messages") or []
        out.append(Detail(f"Fit (fit.json){f', {len(msgs)} notes' if msgs else ''}",
                          _messages_html(msgs) + mapping_html(data.fit, skip=("messages",))))
    return out


def run_page(root: Path, scenes: bool = True, size: tuple[int, int] = (800, 800)) -> Page:
    """The page of one run directory (rendering its missing default scenes first)."""
    scene_notes: list[str] = []
    with RunData(root) as run:
        if run.has_h5:
            # a missing or damaged run.h5 is rebuilt here, first: run.notes says so on the page
            with contextlib.suppress(TaplabError):
                run.open()
        if scenes and run.has_h5:
            _, scene_notes = default_scenes(root, size)
        data = collect(root, run)
        fitted = [f for f in data.figures
                  if f.group == "compaction" and f.path.name != OVERVIEW_PNG]
        if fitted:  # the analyses drew compaction: the report's own stand-in is not needed
            data.figures = [f for f in data.figures if f.path.name != OVERVIEW_PNG]
        elif data.summary and compaction_overview(data.summary,
                                                  run.layout.figures / OVERVIEW_PNG):
            data.figures = find_figures(run.layout.figures)  # redrawn: the run may have grown
    page = Page("run", root.name, root, str(data.params.get("description") or ""),
                notes=data.notes)
    page.headline = headline_html(run_headline(data.sources()))
    page.sections = figure_sections(data.figures, RunLayout(root).figures, scene_notes)
    if not data.figures:
        page.sections.insert(0, Section("Figures", "figures", notes=[
            "no figures yet: run taplab analyze, taplab fit, taplab model"]))
    page.details = run_details(data)
    return page


def write_report(root: str | os.PathLike[str], out: str | os.PathLike[str] | None = None,
                 scenes: bool = True, size: tuple[int, int] = (800, 800),
                 members: bool = True) -> Path:
    """Write the report of a run, sweep or replica set ``root``; returns the page's path.

    Parameters
    ----------
    root
        Run directory, or a directory of member runs (``KEY=VALUE``).
    out
        HTML file to write (default ``ROOT/report.html``).
    scenes
        Render the default scenes that are missing first.
    size
        Pixel size of those scenes.
    members
        For a sweep or replica set, write each member's page too (their links need them).
    """
    root = Path(root)
    if sweeps.members(root):
        notes = []
        for member in sweeps.members(root) if members else ():
            try:
                write_report(member, scenes=scenes, size=size)
            except TaplabError as exc:  # one broken member must not hide the others
                notes.append(f"{member.name}: its page could not be written ({exc})")
        page = set_page(root, REPORT_NAME, notes)
    else:
        page = run_page(root, scenes, size)
    target = Path(out) if out is not None else root / REPORT_NAME
    store.write_text_atomic(target, render(page))
    return target


def embedded_images(page: str) -> Iterable[bytes]:
    """The PNG bytes of every ``data:`` image in an HTML page (for checking a report)."""
    marker = 'src="data:image/png;base64,'
    start = page.find(marker)
    while start >= 0:
        begin = start + len(marker)
        end = page.index('"', begin)
        yield base64.b64decode(page[begin:end])
        start = page.find(marker, end)
