"""The HTML of a report page: its parts, the style sheet and template, tables and numbers as text.

A page (:class:`Page`) is a title, notes, a headline (trusted HTML built by
:mod:`taplab.analysis.pipeline.report_headline`), sections of figures or tables
(:class:`Section`) and details folded away (:class:`Detail`). Every text that comes from a
run directory is escaped; every image is a ``data:`` URL; the style sheet is inline; there is
no script. Tables never make the page wider than its column: key-value tables wrap their
cells, record tables scroll inside their own box.
"""

from __future__ import annotations

import datetime as _dt
import html
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from taplab.analysis.pipeline.report_figures import SCENES, Figure, group_of, grouped
from taplab.analysis.pipeline.runview import RANGES_FILE
from taplab.workflow import store

#: Keys whose values are long per-tap tables: shown as head and tail only.
TABLE_ROWS = 6


# ------------------------------------------------------------------------------ numbers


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


# ------------------------------------------------------------------------------ tables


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


#: Key segments that only say where a value was copied from: ``scene.derived.timestep_s``
#: repeats ``scene.timestep_s``, ``inputs.scene.beads.friction`` repeats
#: ``scene.beads.friction``.
COPY_SEGMENTS = ("derived", "inputs")


def _canonical(key: str) -> str:
    return ".".join(p for p in key.split(".") if p not in COPY_SEGMENTS)


def _covered(value: Any, shown: Any) -> bool:
    """Whether ``value`` tells nothing ``shown`` does not: equal, or records each a subset."""
    if value == shown:
        return True
    if is_records(value) and is_records(shown) and len(value) == len(shown):
        return all(all(k in b and b[k] == v for k, v in a.items())
                   for a, b in zip(value, shown, strict=True))
    return False


def unique_rows(rows: Iterable[tuple[str, Any]]) -> list[tuple[str, Any]]:
    """Rows without the copies, the first of each kept.

    A row is a copy when its key differs from an earlier one's only by
    :data:`COPY_SEGMENTS` and its value is equal, or (a list of records) each of its records
    is part of the earlier one's.
    """
    seen: dict[str, Any] = {}
    out = []
    for key, value in rows:
        canon = _canonical(key)
        if canon in seen and _covered(value, seen[canon]):
            continue
        seen.setdefault(canon, value)
        out.append((key, value))
    return out


def is_records(value: Any) -> bool:
    """True for a non-empty list of mappings (shown as a table of records)."""
    return (isinstance(value, list) and len(value) > 0
            and all(isinstance(v, Mapping) for v in value))


def scroll(inner: str) -> str:
    """``inner`` in a box that scrolls sideways when wider than the page's column."""
    return f'<div class="scroll">{inner}</div>'


def records_html(rows: Sequence[Mapping[str, Any]], keep: int = TABLE_ROWS) -> str:
    """A list of records as an HTML table, abridged to its first and last ``keep`` rows.

    The table scrolls inside its own box when it has more columns than the page is wide.
    """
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
            cells = "".join(f"<td>{html.escape(_cell(r.get(c)))}</td>" for c in columns)
            body.append(f"<tr>{cells}</tr>")
    return scroll(f'<table class="records"><thead><tr>{head}</tr></thead>'
                  f"<tbody>{''.join(body)}</tbody></table>")


def _cell(value: Any) -> str:
    if isinstance(value, Mapping):  # e.g. a per-tap {"1e-10": f, ...}: key: value pairs
        return ", ".join(f"{k}: {fmt(v)}" for k, v in value.items())
    return fmt(value)


def table_html(head: Sequence[str], rows: Sequence[Sequence[Any]], css: str = "") -> str:
    """A plain table: a header row, then rows of cells (text, escaped; None as ``—``)."""
    th = "".join(f"<th>{html.escape(str(h))}</th>" for h in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape('—' if c is None else str(c))}</td>"
                                    for c in r) + "</tr>" for r in rows)
    cls = f' class="{html.escape(css)}"' if css else ""
    return f"<table{cls}><thead><tr>{th}</tr></thead><tbody>{body}</tbody></table>"


def kv_html(rows: Iterable[tuple[str, str]]) -> str:
    """(key, text) rows as a two-column table that wraps its cells to the page's width."""
    body = "".join(f'<tr><td class="key">{html.escape(k)}</td><td>{html.escape(v)}</td></tr>'
                   for k, v in rows)
    return f'<table class="kv"><tbody>{body}</tbody></table>' if body else ""


def mapping_html(obj: Mapping[str, Any], skip: Sequence[str] = ()) -> str:
    """A nested mapping as key-value tables, its lists of records as record tables.

    Copies (:func:`unique_rows`) are shown once; top-level keys in ``skip`` are left out
    (shown elsewhere: their copies are left out too).
    """
    rows, tables = [], []
    for key, value in unique_rows(flatten(obj)):
        if key.split(".")[0] in skip:
            continue  # shown elsewhere, but what copies it is still a copy
        if is_records(value):
            tables.append((key, value))
        else:
            rows.append((key, fmt(value)))
    parts = [kv_html(rows)]
    for key, value in tables:
        parts.append(f"<h4><code>{html.escape(key)}</code></h4>{records_html(value)}")
    return "".join(parts)


# ------------------------------------------------------------------------------ page


@dataclass
class Section:
    """A section of the page: a heading, then text, trusted HTML, notes and figures.

    ``html`` is inserted as is: build it with the functions of this module, which escape
    what they are given. ``columns`` is 1 (full column width) or 2 (side by side).
    """

    heading: str
    anchor: str
    intro: str = ""
    html: str = ""
    notes: list[str] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    columns: int = 1


@dataclass
class Detail:
    """A block folded away under ``<details>``: a one-line summary and trusted HTML."""

    title: str
    html: str


@dataclass
class Page:
    """One report page (of a run, a sweep or a set of replicas)."""

    kind: str
    name: str
    root: Path
    description: str = ""
    notes: list[str] = field(default_factory=list)
    headline: str = ""
    sections: list[Section] = field(default_factory=list)
    details: list[Detail] = field(default_factory=list)


def anchor(text: str) -> str:
    """An id for ``text``: lower case letters, digits, ``-``, ``=`` and ``.``."""
    out = re.sub(r"[^a-z0-9=.]+", "-", text.lower()).strip("-")
    return out or "section"


STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto 4em; max-width: 64em;
       padding: 0 1.5em; color: #222; line-height: 1.4; }
h1 { font-size: 1.6em; margin-bottom: .2em; } h2 { border-bottom: 1px solid #ccc;
margin-top: 2em; } h3 { font-size: 1.05em; margin: 1.2em 0 .3em; } h4 { margin: .8em 0 .2em;
font-size: .95em; font-weight: normal; }
p.lede { font-size: 1.05em; margin-top: .2em; } p.meta { color: #666; font-size: .85em; }
p.note { color: #8a3b00; background: #fff4e5; border-left: 4px solid #f0a040;
         padding: .3em .6em; } p.info { color: #555; font-size: .9em; }
nav { font-size: .9em; } nav a { margin-right: .8em; white-space: nowrap; }
code { overflow-wrap: anywhere; }
table { border-collapse: collapse; font-size: .9em; margin: .4em 0 1em; }
td, th { border: 1px solid #ddd; padding: .25em .6em; text-align: left; vertical-align: top; }
th { background: #f6f6f6; }
table.kv { width: 100%; table-layout: fixed; } table.kv td { overflow-wrap: anywhere; }
table.kv td.key { width: 34%; font-family: monospace; color: #444; }
table.records td, table.records th { white-space: nowrap; } td.gap { text-align: left;
color: #888; }
table.members td, table.members th { white-space: normal; min-width: 4em; }
table.members td:first-child { white-space: nowrap; }
table.members tr.paper td { color: #555; font-style: italic; }
.scroll { overflow-x: auto; max-width: 100%; margin: .4em 0 1em; }
.scroll table { margin: 0; }
table.headline { width: 100%; table-layout: fixed; font-size: .92em; }
table.headline td, table.headline th { overflow-wrap: anywhere; }
table.headline col.q { width: 22%; } table.headline col.r { width: 30%; }
table.headline.compact col.q { width: 40%; }
table.headline tr.group th { background: #eaeef3; font-size: 1.02em; }
table.headline td.run { font-weight: 600; }
table.headline td.missing { font-weight: normal; color: #777; }
table.headline .why { display: block; font-weight: normal; font-size: .88em; color: #777; }
.pass { color: #17692b; font-weight: 600; } .fail { color: #a01010; font-weight: 600; }
.figs { display: grid; gap: 1.2em; margin: .6em 0 1em; }
.figs.cols1 { grid-template-columns: minmax(0, 1fr); }
.figs.cols2 { grid-template-columns: repeat(2, minmax(0, 1fr)); }
figure { margin: 0; } figure img { display: block; width: 100%; height: auto;
box-sizing: border-box; border: 1px solid #eee; }
figcaption { font-size: .88em; color: #444; margin-top: .3em; }
figcaption code { color: #888; font-size: .92em; }
details { border: 1px solid #ddd; border-radius: 4px; padding: .3em .8em; margin: .5em 0; }
details > summary { cursor: pointer; font-weight: 600; }
details[open] > summary { margin-bottom: .4em; }
"""

TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>taplab {{ page.kind }} {{ page.name }}</title>
<style>{{ style | safe }}</style></head><body>
<header>
<h1>taplab {{ page.kind }} <code>{{ page.name }}</code></h1>
{% if page.description %}<p class="lede">{{ page.description }}</p>{% endif %}
<p class="meta">Report written {{ when }} from <code>{{ page.root }}</code>. Everything on
this page is read from that directory; every figure is embedded.</p>
{% for n in page.notes %}<p class="note">{{ n }}</p>
{% endfor %}
<nav><a href="#result">Result</a>
{% for s in page.sections %}<a href="#{{ s.anchor }}">{{ s.heading }}</a>
{% endfor %}{% if page.details %}<a href="#details">Details</a>{% endif %}</nav>
</header>
<section id="result"><h2>Result</h2>
{{ page.headline | safe }}
</section>
{% for s in page.sections %}
<section id="{{ s.anchor }}"><h2>{{ s.heading }}</h2>
{% if s.intro %}<p>{{ s.intro }}</p>{% endif %}
{{ s.html | safe }}
{% for n in s.notes %}<p class="info">{{ n }}</p>
{% endfor %}
{% if s.figures %}<div class="figs cols{{ s.columns }}">
{% for f in s.figures %}<figure><img src="{{ f.src }}" alt="{{ f.caption }}">
<figcaption>{{ f.caption }} <code>{{ prefix }}{{ f.path.as_posix() }}</code></figcaption>
</figure>
{% endfor %}</div>{% endif %}
</section>
{% endfor %}
{% if page.details %}<section id="details"><h2>Details</h2>
{% for d in page.details %}<details><summary>{{ d.title }}</summary>
{{ d.html | safe }}
</details>
{% endfor %}</section>{% endif %}
</body></html>
"""


def render(page: Page, figures_prefix: str = "figures/") -> str:
    """The HTML text of ``page``; figure paths are shown after ``figures_prefix``."""
    import jinja2

    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined)
    return env.from_string(TEMPLATE).render(
        page=page, style=STYLE, prefix=figures_prefix,
        when=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"))


# ------------------------------------------------------------------------------ figures


_SCALE_LABELS = {"force": ("normal force f_n", "N"), "speed": ("speed |v|", "m/s"),
                 "displacement": ("displacement |u| (affine part removed)", "m"),
                 "displacement_lab": ("displacement |u| (lab frame)", "m")}


def scene_scales(figures_dir: Path) -> list[tuple[str, str]]:
    """The run-wide colour scales of the rendered scenes, from their cache file."""
    path = figures_dir / SCENES / RANGES_FILE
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


def figure_sections(figures: list[Figure], figures_dir: Path,
                    scene_notes: Iterable[str] = ()) -> list[Section]:
    """One section per group of figures, in page order; the scenes side by side."""
    out = []
    scene_notes = list(scene_notes)
    for group, figs in grouped(figures):
        s = Section(group.heading, anchor(group.key), group.intro, figures=figs)
        if group.key == SCENES:
            s.columns = 2
            scales = scene_scales(figures_dir)
            if scales:
                s.html = ("<p>Colour scales are fixed over all kept states of the run, so "
                          "frames compare:</p>" + kv_html(scales))
            s.notes = scene_notes
            scene_notes = []
        out.append(s)
    if scene_notes:  # no scene could be drawn: say so where the scenes would be
        g = group_of(SCENES)
        out.append(Section(g.heading, anchor(g.key), notes=scene_notes))
    return out
