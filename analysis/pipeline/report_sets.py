"""The report page of a directory of runs: a sweep (``KEY=VALUE`` members) or a set of replicas.

The page leads with its fit.json (``taplab fit SWEEP``): one row per member (phi_s, alpha and
beta with their 95 % intervals, tau at t_w = 10 and 100, the trap model's x) beside the
paper's values, and the members that could not be fitted with the reason. An aggregated
fit.json (``K_mean`` / ``K_sem`` keys, e.g. over replicas) gets the headline table of a run
with mean ± sem. Then the directory's own figures (Figs. 1 and 3 over the members), then one
section per member: its headline numbers and a link to its own page.

:func:`replica_sections` is the hook for what only a set of replicas shows.
"""

from __future__ import annotations

import html
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any
from urllib.parse import quote

from taplab.analysis.pipeline import report_replicas
from taplab.analysis.pipeline.numtext import interval, num
from taplab.analysis.pipeline.packs import TW_COMPARE, sweep_row
from taplab.analysis.pipeline.report_data import ReportData, collect
from taplab.analysis.pipeline.report_figures import find_figures
from taplab.analysis.pipeline.report_headline import run_headline
from taplab.analysis.pipeline.report_html import (
    Detail,
    Page,
    Section,
    anchor,
    figure_sections,
    mapping_html,
    scroll,
)
from taplab.analysis.pipeline.report_numbers import Sources, headline_html
from taplab.workflow import replicas, sweeps
from taplab.workflow.errors import TaplabError
from taplab.workflow.layout import RunLayout
from taplab.workflow.rundata import RunData

REPLICA_SET = "set of replicas"
SWEEP = "sweep"


def replica_sections(root: Path) -> list[Section]:
    """Sections the page of a set of replicas adds after its headline.

    The hook for the replicas' own view. The aggregation of their fits writes ``fit.json``
    with ``K_mean`` / ``K_sem`` keys, which the headline already shows as mean ± sem; what
    only replicas have (their seeds from ``replicas.json``, the pack-to-pack scatter of each
    number, figures over the replicas) goes here, as
    :class:`~taplab.analysis.pipeline.report_html.Section` objects, placed after the
    members table.

    Parameters
    ----------
    root
        The directory of the replica set (members ``replica=K``).
    """
    return [Section(heading, anchor(heading), html=frag)
            for heading, frag in report_replicas.replica_sections(root)]


def set_kind(root: Path, members: Sequence[Path]) -> str:
    """:data:`REPLICA_SET` when ``root`` holds replicas (a manifest or only ``replica=K``)."""
    try:
        manifest = replicas.read_manifest(root)
    except ValueError:
        manifest = None
    if manifest is not None or (members and all(replicas.replica_of(m) is not None
                                                for m in members)):
        return REPLICA_SET
    return SWEEP


def _link(member: Path, report_name: str) -> str:
    label = html.escape(sweeps.label(member))
    if not (member / report_name).is_file():
        return label
    href = html.escape(f"{quote(member.name, safe='=')}/{report_name}")
    return f'<a href="{href}">{label}</a>'


#: Columns of the members table: (heading, key of the fit.json row, its interval's key).
COLUMNS: tuple[tuple[str, str, str | None], ...] = (
    ("φ_s", "phi_s", None),
    ("kept states", "n_rest_states", None),
    ("α [95 %]", "alpha", "alpha_ci95"),
    ("β [95 %]", "beta", "beta_ci95"),
    *((f"τ(t_w = {tw})", f"tau_at_tw.{tw}", None) for tw in TW_COMPARE),
    ("x [95 %]", "dsigma_over_sigma0|x", "dsigma_over_sigma0_ci95"),
)
#: The paper's values under the columns (in short: the headline of a run has them in full).
PAPER_ROW = {"phi_s": "several, above 0.64", "alpha": "≈ 0.8 ± 0.2, whatever φ_s",
             "beta": "1.2 ± 0.2", f"tau_at_tw.{TW_COMPARE[0]}": "rather insensitive to φ_s",
             "dsigma_over_sigma0|x": "1/20 (Fig. 4)"}


def _value(row: Mapping[str, Any], key: str) -> Any:
    """``row[key]``, ``key`` being ``a.b`` for ``row[a][b]`` and ``a|b`` for a, else b."""
    for alt in key.split("|"):
        head, _, tail = alt.partition(".")
        v = row.get(head)
        v = v.get(tail) if tail and isinstance(v, Mapping) else v
        if v is not None:
            return v
    return None


def _cell(row: Mapping[str, Any], key: str, ci: str | None) -> str:
    if ci is not None:
        return interval(_value(row, key), row.get(ci))
    return num(_value(row, key), 4 if key == "phi_s" else 3)


def members_table(rows: Sequence[Mapping[str, Any]], not_fitted: Sequence[Mapping[str, Any]],
                  links: Mapping[str, str]) -> str:
    """The rows of a sweep's fit.json as a table (scrolling in its box), the paper's last."""
    heads = "".join(f"<th>{html.escape(h)}</th>" for h, _, _ in COLUMNS)
    body = []
    for r in rows:
        label = str(r.get("label"))
        cells = "".join(f"<td>{html.escape(_cell(r, k, ci))}</td>" for _, k, ci in COLUMNS)
        body.append(f"<tr><td>{links.get(label, html.escape(label))}</td>{cells}</tr>")
    for r in not_fitted:
        label = str(r.get("label"))
        body.append(f"<tr><td>{links.get(label, html.escape(label))}</td>"
                    f'<td class="missing" colspan="{len(COLUMNS)}">not fitted: '
                    f"{html.escape(str(r.get('message', '')))}</td></tr>")
    paper = "".join(f"<td>{html.escape(PAPER_ROW.get(k, ''))}</td>" for _, k, _ in COLUMNS)
    body.append(f'<tr class="paper"><td>paper (experiment)</td>{paper}</tr>')
    return scroll(f'<table class="records members"><thead><tr><th>member</th>{heads}</tr>'
                  f"</thead><tbody>{''.join(body)}</tbody></table>")


def _member_data(members: Iterable[Path]) -> list[tuple[Path, ReportData | None, str]]:
    out = []
    for m in members:
        try:
            out.append((m, collect(m, figures=False), ""))
        except TaplabError as exc:
            out.append((m, None, str(exc)))
    return out


def set_page(root: Path, report_name: str, notes: Iterable[str] = ()) -> Page:
    """The page of the sweep or replica set ``root`` (its members' pages linked, not made)."""
    members = sweeps.members(root)
    kind = set_kind(root, members)
    page = Page(kind, root.name, root, notes=list(notes))
    try:
        with RunData(root, rebuild=False) as d:
            fit = d.fit_json()
    except TaplabError as exc:
        fit = {}
        page.notes.append(f"the fit of the set could not be read: {exc}")
    data = _member_data(members)
    first = next((d for _, d, _ in data if d is not None), None)
    key = sorted({m.name.partition("=")[0] for m in members})
    page.description = (f"{len(members)} runs, one per value of {', '.join(key)}"
                        + (f"; protocol: {first.params['description']}"
                           if first and first.params.get("description") else ""))
    links = {sweeps.label(m): _link(m, report_name) for m in members}
    parts = []
    if any(k.endswith("_mean") for k in fit):
        groups = run_headline(Sources(first.params if first else {}, {}, fit))
        parts.append(headline_html(groups, f"this {kind}"))
    rows = fit.get("members") if isinstance(fit.get("members"), list) else None
    if rows is None:  # not fitted as a set: the members' own fits, where they have one
        rows = [sweep_row(m, sweeps.label(m), d.fit) for m, d, _ in data if d and d.fit]
        if not fit:
            page.notes.append(f"no fit.json of the {kind}: run taplab fit {root} (the table "
                              "shows the members' own fits)")
    failed = fit.get("not_fitted") if isinstance(fit.get("not_fitted"), list) else []
    parts.append(f"<h3>Members</h3>{members_table(rows, failed, links)}")
    page.headline = "".join(parts)
    if kind == REPLICA_SET:
        page.sections.extend(replica_sections(root))
    figures = RunLayout(root).figures
    page.sections.extend(figure_sections(find_figures(figures), figures))
    for m, d, err in data:
        label = sweeps.label(m)
        s = Section(f"Member {label}", anchor(f"member-{label}"))
        link = links[label]
        s.html = (f"<p>Its own page: {link}.</p>" if "<a " in link else
                  f"<p>No page of its own yet: taplab report {html.escape(str(m))}</p>")
        if d is None:
            s.notes.append(f"could not be read: {err}")
        else:
            groups = run_headline(d.sources())[:1]
            s.html += headline_html(groups, label, compare=False)
            s.notes.extend(d.notes)
        page.sections.append(s)
    if fit:
        page.details.append(Detail(f"Fit of the {kind} (fit.json)",
                                   mapping_html(fit, skip=("members", "not_fitted"))))
    manifest = None
    if kind == REPLICA_SET:
        try:
            manifest = replicas.read_manifest(root)
        except ValueError as exc:
            page.notes.append(f"the replicas' manifest could not be read: {exc}")
    if isinstance(manifest, Mapping):
        page.details.append(Detail("Replicas (manifest)", mapping_html(manifest)))
    return page
