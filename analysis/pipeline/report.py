"""One self-contained HTML page per run: parameters, summary numbers, every figure, scenes.

The page embeds every PNG as base64 and its style sheet inline, so it can be mailed or
archived as one file. It shows what the run directory holds and makes nothing up: the figures
are those the analyses wrote into ``RUN/figures/`` (any depth), grouped by what their file
names say; missing default scenes are rendered first unless asked not to.
"""

from __future__ import annotations

import base64
import contextlib
import datetime as _dt
import html
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from taplab.analysis import scenes as sc
from taplab.analysis.figures.report import compaction_overview
from taplab.analysis.pipeline import render as cr
from taplab.analysis.pipeline.report_replicas import write_replica_report
from taplab.analysis.pipeline.runview import RunView
from taplab.workflow import replicas, store
from taplab.workflow.errors import TaplabError
from taplab.workflow.layout import H5, RunLayout
from taplab.workflow.rundata import RunData

REPORT_NAME = "report.html"

#: Figure groups, in page order: (heading, words looked for in the file's relative path).
GROUPS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("Compaction", ("compaction", "packing", "phi")),
    ("Force distributions", ("force", "fn_", "ft_", "pdf", "network", "joint")),
    ("Yield fraction", ("yield", "slid", "sliding", "coulomb", "mobil", "omega", "p_rej")),
    ("Correlations and fits", ("correlation", "corr", "g_tw", "aging", "tau", "dws", "fit")),
    ("Model comparison", ("model", "trap")),
)
#: Headings tried first: their words are more specific ("fit_trap_model" is a comparison).
_PRIORITY = ("Model comparison",)
SCENES_HEADING = "Rendered scenes"
OTHER_HEADING = "Other figures"

#: Keys whose values are long per-tap tables: shown as head and tail only.
TABLE_ROWS = 6


@dataclass(frozen=True)
class Figure:
    """One PNG embedded in the page."""

    path: Path          # relative to RUN/figures
    caption: str
    group: str
    data: str           # base64 of the PNG bytes

    @property
    def src(self) -> str:
        return f"data:image/png;base64,{self.data}"


@dataclass
class ReportData:
    """What the page shows, collected from one run directory."""

    root: Path
    params: dict[str, Any] = field(default_factory=dict)
    summary: dict[str, Any] = field(default_factory=dict)
    run_attrs: dict[str, Any] = field(default_factory=dict)
    figures: list[Figure] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def grouped(self) -> list[tuple[str, list[Figure]]]:
        """Figures by heading, in page order, empty groups left out."""
        order = [g for g, _ in GROUPS] + [SCENES_HEADING, OTHER_HEADING]
        out = []
        for heading in order:
            figs = [f for f in self.figures if f.group == heading]
            if figs:
                out.append((heading, figs))
        return out


def classify(rel: Path) -> str:
    """Heading of a figure from its path relative to ``RUN/figures``."""
    parts = [p.lower() for p in rel.parts]
    if parts and parts[0] == "scenes":
        return SCENES_HEADING
    text = "/".join(parts)
    ordered = sorted(GROUPS, key=lambda g: g[0] not in _PRIORITY)
    for heading, words in ordered:
        if any(w in text for w in words):
            return heading
    return OTHER_HEADING


#: What each rendered scene shows, appended to its caption.
SCENE_LEGENDS: dict[str, str] = {
    "pile": "beads coloured by the field named, clipped at mid-thickness to show the inside",
    "forces": "strong force network: tubes between bead centres (and to wall contacts) whose "
              "radius and colour follow f_n, drawn for f_n above the run's mean",
    "sliding": "contacts that slid during this tap (red tubes) among all contacts (grey)",
    "displacement": "bead displacements since the previous kept state, affine part removed; "
                    "arrow length and colour follow |u|",
}


def caption_of(rel: Path) -> str:
    """A caption from a figure's file name: ``force_pdf_000010`` -> ``force pdf, ... tap 10``."""
    stem = rel.stem
    words = stem.replace("-", "_").split("_")
    tap = None
    if words and words[-1].isdigit() and len(words[-1]) == 6:
        tap = int(words.pop())
    text = " ".join(w for w in words if w)
    if tap is not None:
        text = f"{text}, state after tap {tap}"
    legend = SCENE_LEGENDS.get(words[0]) if rel.parts[0] == "scenes" and words else None
    return f"{text}: {legend}" if legend else text


def find_figures(figures_dir: Path) -> list[Figure]:
    """Every PNG under ``figures_dir``, sorted by group then path, read and encoded."""
    if not figures_dir.is_dir():
        return []
    figs = []
    for png in sorted(figures_dir.rglob("*.png")):
        if png.name.startswith("."):
            continue  # temporary files of an atomic write in progress
        rel = png.relative_to(figures_dir)
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        figs.append(Figure(rel, caption_of(rel), classify(rel), data))
    return figs


def _run_attrs(run: RunData) -> dict[str, Any]:
    if not run.has_h5:
        return {}
    try:
        out = {k: _plain(v) for k, v in run.attrs().items()}
        taps = run.kept_taps()
        out["kept states"] = len(taps)
        if taps:
            out["kept taps"] = f"{taps[0]} … {taps[-1]}"
        return out
    except TaplabError as exc:
        return {H5: f"unreadable ({exc})"}


def _plain(value: Any) -> Any:
    if hasattr(value, "tolist"):
        value = value.tolist()
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    return value


def collect(root: str | os.PathLike[str], run: RunData | None = None) -> ReportData:
    """Read params.json, summary.json, the root attributes of run.h5 and every figure.

    ``run`` is the run already open, if any: its notes (a rebuilt run.h5) are shown too.
    """
    with contextlib.nullcontext(run) if run is not None else RunData(root) as run:
        layout = run.layout
        data = ReportData(layout.root)
        for attr, path, read in (("params", layout.params, run.params_json),
                                 ("summary", layout.summary, lambda: run.summary)):
            try:
                value = read()
            except TaplabError as exc:
                data.notes.append(f"{path.name} could not be read: {exc}")
                continue
            if path.is_file():
                setattr(data, attr, value)
            else:
                data.notes.append(f"{path.name} is missing")
        data.run_attrs = _run_attrs(run)
        data.notes.extend(run.notes)
    data.figures = find_figures(layout.figures)
    if not data.figures:
        data.notes.append("no figures yet: run `taplab analyze`, `taplab fit`, `taplab model`")
    return data


# ------------------------------------------------------------------------------ formatting


def fmt(value: Any) -> str:
    """A value as short text: 4 significant digits for floats, lists abridged."""
    if isinstance(value, bool) or value is None:
        return str(value).lower() if value is not None else "—"
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, (list, tuple)):
        if len(value) > 8:
            head = ", ".join(fmt(v) for v in value[:3])
            tail = ", ".join(fmt(v) for v in value[-2:])
            return f"[{head}, …, {tail}] ({len(value)} values)"
        return "[" + ", ".join(fmt(v) for v in value) + "]"
    return str(value)


def flatten(obj: Mapping[str, Any], prefix: str = "") -> list[tuple[str, Any]]:
    """Nested mappings as (dotted key, leaf value) rows; lists of mappings stay leaves."""
    rows: list[tuple[str, Any]] = []
    for key, value in obj.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping):
            rows.extend(flatten(value, name + "."))
        else:
            rows.append((name, value))
    return rows


def _is_table(value: Any) -> bool:
    return (isinstance(value, list) and len(value) > 0
            and all(isinstance(v, Mapping) for v in value))


def table_html(rows: list[Mapping[str, Any]], keep: int = TABLE_ROWS) -> str:
    """A list of records as an HTML table, abridged to its first and last ``keep`` rows."""
    columns: list[str] = []
    for r in rows:
        columns.extend(c for c in r if c not in columns)
    shown: list[Mapping[str, Any] | None] = list(rows)
    if len(rows) > 2 * keep:
        shown = [*rows[:keep], None, *rows[-keep:]]
    head = "".join(f"<th>{html.escape(str(c))}</th>" for c in columns)
    body = []
    for r in shown:
        if r is None:
            body.append(f'<tr><td colspan="{len(columns)}" class="gap">… '
                        f"{len(rows) - 2 * keep} rows …</td></tr>")
        else:
            cells = "".join(f"<td>{html.escape(fmt(r.get(c)))}</td>" for c in columns)
            body.append(f"<tr>{cells}</tr>")
    return (f'<table class="records"><thead><tr>{head}</tr></thead>'
            f"<tbody>{''.join(body)}</tbody></table>")


Section = tuple[str, list[tuple[str, str]], list[tuple[str, str]]]


def sections(obj: Mapping[str, Any]) -> list[Section]:
    """Top-level keys as sections: (name, [(key, value text)], [(key, table html)])."""
    out = []
    loose: dict[str, Any] = {}
    for key, value in obj.items():
        if isinstance(value, Mapping):
            out.append(_section(str(key), value))
        else:
            loose[str(key)] = value
    if loose:
        out.insert(0, _section("", loose))
    return out


def _section(name: str, value: Mapping[str, Any]) -> Section:
    rows, tables = [], []
    for key, leaf in flatten(value):
        if _is_table(leaf):
            tables.append((key, table_html(leaf)))
        else:
            rows.append((key, fmt(leaf)))
    return name, rows, tables


_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<title>taplab run {{ name }}</title>
<style>
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 70em; color: #222; }
h1 { font-size: 1.5em; } h2 { border-bottom: 1px solid #ccc; margin-top: 2em; }
h3 { font-size: 1.05em; margin-bottom: .3em; }
table { border-collapse: collapse; font-size: .9em; margin: .5em 0 1em; }
td, th { border: 1px solid #ddd; padding: .2em .6em; text-align: left; vertical-align: top; }
td.key { font-family: monospace; color: #444; } td.gap { text-align: center; color: #888; }
.figs { display: flex; flex-wrap: wrap; gap: 1em; }
figure { margin: 0; max-width: 32em; } figure img { width: 100%; border: 1px solid #eee; }
figcaption { font-size: .85em; color: #555; } .note { color: #a40; }
</style></head><body>
<h1>taplab run <code>{{ name }}</code></h1>
<p>Report written {{ when }} from <code>{{ root }}</code>. Everything on this page is read from
the run directory; every figure is embedded.</p>
{% for n in notes %}<p class="note">{{ n }}</p>{% endfor %}
{% if run_attrs %}<h2>Run</h2><table>
{% for k, v in run_attrs %}<tr><td class="key">{{ k }}</td><td>{{ v }}</td></tr>{% endfor %}
</table>{% endif %}
{% macro show(title, secs) %}
<h2>{{ title }}</h2>
{% for name, rows, tables in secs %}
{% if name %}<h3>{{ name }}</h3>{% endif %}
{% if rows %}<table>{% for k, v in rows %}<tr><td class="key">{{ k }}</td><td>{{ v }}</td></tr>
{% endfor %}</table>{% endif %}
{% for k, t in tables %}<p><code>{{ k }}</code></p>{{ t | safe }}{% endfor %}
{% endfor %}
{% endmacro %}
{% if params %}{{ show("Protocol and scene parameters (params.json)", params) }}{% endif %}

{% if summary %}{{ show("Summary numbers (summary.json)", summary) }}{% endif %}
{% for heading, figs in groups %}
<h2>{{ heading }}</h2>
{% if heading == scenes_heading and scene_scales %}<p>Scenes are rendered off-screen by
<code>taplab render</code>, clipped at mid-thickness of the cell (y), camera fixed by the cell
walls. Colour scales are fixed over all kept states of the run, so frames compare:</p>
<table>{% for k, v in scene_scales %}<tr><td class="key">{{ k }}</td><td>{{ v }}</td></tr>
{% endfor %}</table>{% endif %}
<div class="figs">
{% for f in figs %}<figure><img src="{{ f.src }}" alt="{{ f.caption }}">
<figcaption>{{ f.caption }} <code>figures/{{ f.path.as_posix() }}</code></figcaption></figure>
{% endfor %}</div>
{% endfor %}
</body></html>
"""


def _ordered_params(params: Mapping[str, Any]) -> dict[str, Any]:
    # Protocol (its stages) and scene first: what a reader checks before trusting a number.
    first = [k for k in ("name", "description", "run_hash", "protocol", "stages", "scene")
             if k in params]
    return {**{k: params[k] for k in first},
            **{k: v for k, v in params.items() if k not in first}}


def render_html(data: ReportData) -> str:
    """The HTML page of ``data`` as text."""
    import jinja2

    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    tmpl = env.from_string(_TEMPLATE)
    return tmpl.render(
        name=data.root.name, root=str(data.root),
        when=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        notes=data.notes, run_attrs=[(k, fmt(v)) for k, v in data.run_attrs.items()],
        params=sections(_ordered_params(data.params)), summary=sections(data.summary),
        groups=data.grouped(),
        scenes_heading=SCENES_HEADING, scene_scales=_scene_scales(data.root),
    )


_SCALE_LABELS = {"force": ("normal force f_n", "N"), "speed": ("speed |v|", "m/s"),
                 "displacement": ("displacement |u| (affine part removed)", "m"),
                 "displacement_lab": ("displacement |u| (lab frame)", "m")}


def _scene_scales(root: Path) -> list[tuple[str, str]]:
    """The run-wide colour scales used by the rendered scenes, from their cache file."""
    path = RunLayout(root).figures / "scenes" / "colour_ranges.json"
    if not path.is_file():
        return []
    try:
        cache = store.read_json(path)
    except ValueError:
        return []
    rows = []
    for key, (label, unit) in _SCALE_LABELS.items():
        rng = cache.get(key)
        if isinstance(rng, Mapping):
            text = f"{fmt(rng.get('lo'))} … {fmt(rng.get('hi'))} {unit}"
            if "mean" in rng:
                text += f" (run mean {fmt(rng['mean'])} {unit})"
            rows.append((label, text))
    return rows


def default_scenes(root: Path, size: tuple[int, int] = (800, 800),
                   only_missing: bool = True) -> tuple[list[Path], list[str]]:
    """Render the default scenes of the last kept state into ``RUN/figures/scenes``.

    The pile coloured by coordination number and the strong force network always; the slid
    contacts when the contact analysis marked them; the displacements when there are two
    kept states. Returns the files written and notes on what could not be drawn.
    """
    written: list[Path] = []
    notes: list[str] = []
    with RunView(root) as run:
        taps = run.taps()
        if not taps:
            return written, ["no kept state in run.h5: no scenes rendered"]
        tap = taps[-1]
        wanted: list[cr.RenderOptions] = [cr.RenderOptions("pile", "coordination", size=size),
                                          cr.RenderOptions("forces", size=size)]
        pairs = run.read(tap, "pairs", "id_i") if run.has(tap, "pairs", "id_i") else []
        # Slid contacts come from /analysis, or are detected against the previous state.
        if len(taps) > 1 or run.slid(tap, len(pairs)) is not None:
            wanted.append(cr.RenderOptions("sliding", size=size))
        if len(taps) > 1:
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


OVERVIEW_PNG = "report_compaction_overview.png"
def write_report(root: str | os.PathLike[str], out: str | os.PathLike[str] | None = None,
                 scenes: bool = True, size: tuple[int, int] = (800, 800)) -> Path:
    """Write the report of run ``root``; returns its path (default ``RUN/report.html``).

    Parameters
    ----------
    root
        Run directory, or a replica set
        (:func:`~taplab.analysis.pipeline.report_replicas.write_replica_report`).
    out
        HTML file to write.
    scenes
        Render the default scenes that are missing first.
    size
        Pixel size of those scenes.
    """
    root = Path(root)
    if replicas.is_set(root):  # a replica set has its own page (report_replicas)
        return write_replica_report(root, out)
    notes: list[str] = []
    with RunData(root) as run:
        if run.has_h5:
            # a missing or damaged run.h5 is rebuilt here, first: run.notes says so on the page
            with contextlib.suppress(TaplabError):
                run.open()
        if scenes and run.has_h5:
            _, notes = default_scenes(root, size)
        data = collect(root, run)
        fitted = [f for f in data.figures
                  if f.group == "Compaction" and f.path.name != OVERVIEW_PNG]
        if fitted:  # the analyses drew compaction: the report's own stand-in is not needed
            data.figures = [f for f in data.figures if f.path.name != OVERVIEW_PNG]
        elif data.summary and compaction_overview(data.summary,
                                                  RunLayout(root).figures / OVERVIEW_PNG):
            data = collect(root, run)  # redrawn each time: the run may have grown
    data.notes.extend(notes)
    target = Path(out) if out is not None else root / REPORT_NAME
    store.write_text_atomic(target, render_html(data))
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
