"""What the page of a replica set adds: its seeds, its pack-to-pack numbers, its replicas.

``taplab report SET`` on a replica set (a directory holding ``replicas.json``) writes the set's
page (:func:`taplab.analysis.pipeline.report_sets.set_page`) with these sections, read from
what ``taplab fit SET`` wrote (``SET/fit.json``, :mod:`taplab.analysis.pipeline.fit_replicas`).
Each replica's own page is ``taplab report SET/replica=K``; the set's page links to them.
"""

from __future__ import annotations

import html
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from taplab.analysis.pipeline.fit import FIT_JSON
from taplab.analysis.pipeline.packs import SCALARS
from taplab.analysis.pipeline.report_html import table_html
from taplab.workflow import replicas, store

REPORT_NAME = "report.html"



def _fmt(v: Any, digits: int = 4) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def _table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    return table_html(head, [[_fmt(c) for c in r] for r in rows])


def replica_sections(root: str | Path) -> list[tuple[str, str]]:
    """The sections of a replica set's page: ``(heading, HTML)``, in page order.

    Parameters
    ----------
    root
        The replica set.

    Returns
    -------
    list
        The set (its seeds and the replicas' own pages), the pack-to-pack numbers (mean ± sem
        over packs, with how many packs had a value), the yield fraction per gentle tap, the
        replicas one by one (the set's figures are drawn by the page itself). Without
        ``SET/fit.json`` a note says to run ``taplab fit SET``.
    """
    root = Path(root)
    manifest = replicas.read_manifest(root) or {}
    out: list[tuple[str, str]] = []
    links = {p.name: f'<a href="{html.escape(p.name)}/{REPORT_NAME}">page</a>'
             for p in replicas.runs(root) if (p / REPORT_NAME).is_file()}
    rows = [(m.get("replica"), m.get("dir"), m.get("seed"), m.get("run_hash"),
             "run" if (root / str(m.get("dir"))).is_dir() else "not run yet")
            for m in manifest.get("members", [])]
    text = (f"<p>{_fmt(manifest.get('replicas'))} independent packs of protocol "
            f"<code>{html.escape(str(manifest.get('protocol')))}</code>, differing only in "
            "their preparation seed (replica 1 keeps the protocol's own).</p>"
            + _table(("replica", "directory", "seed", "run hash", ""), rows))
    if links:
        text += "<p>Pages of the replicas: " + ", ".join(
            f"{html.escape(k)} ({v})" for k, v in sorted(links.items())) + "</p>"
    out.append(("Replica set", text))
    path = root / FIT_JSON
    if not path.is_file():
        out.append(("Pack-to-pack numbers", '<p class="note">no fit.json yet: run '
                    f"<code>taplab analyze {html.escape(str(root))}</code> and "
                    f"<code>taplab fit {html.escape(str(root))}</code></p>"))
    else:
        try:
            fit = store.read_json(path)
        except ValueError as exc:
            out.append(("Pack-to-pack numbers", f'<p class="note">{html.escape(str(path))} '
                        f"could not be read: {html.escape(str(exc))}</p>"))
        else:
            out.extend(_fit_sections(fit))
    return out


def _fit_sections(fit: dict[str, Any]) -> list[tuple[str, str]]:
    n = fit.get("replicas")
    miss = fit.get("missing", {})
    rows = [(name, what, fit.get(f"{name}_mean"), fit.get(f"{name}_sem"),
             fit.get(f"{name}_n"), miss.get(name, 0)) for name, what in SCALARS]
    for t, mean in (fit.get("tau_at_tw_mean") or {}).items():
        rows.append((f"tau_at_tw[{t}]", f"tau [taps] at t_w = {t}", mean,
                     fit["tau_at_tw_sem"][t], fit["tau_at_tw_n"][t],
                     miss.get(f"tau_at_tw[{t}]", 0)))
    numbers = (f"<p>Over {_fmt(n)} packs: mean and pack-to-pack standard error "
               "(std(ddof=1)/sqrt(n) over the n packs with a value; a pack without one is "
               f"left out and counted). Probing stage <code>{html.escape(str(fit.get('stage')))}"
               "</code>.</p>"
               + _table(("quantity", "what", "mean", "sem", "n packs", "packs without"), rows))
    if fit.get("not_fitted"):
        numbers += "".join(f'<p class="note">replica={m["replica"]} not fitted: '
                           f'{html.escape(str(m["message"]))}</p>' for m in fit["not_fitted"])
    F = _table(("t_w", "F mean", "F sem", "n packs"),
               list(zip(fit.get("F_t_w", []), fit.get("F_mean", []), fit.get("F_sem", []),
                        fit.get("F_n", []), strict=False)))
    keys = ("replica", "seed", "status", "n_particles", "n_F", "F_avg", "phi_s", "alpha",
            "beta", "x", "fitted")
    members = _table(keys, [[m.get(k) for k in keys] for m in fit.get("members", [])])
    return [("Pack-to-pack numbers", numbers),
            ("Yield fraction per gentle tap (summary.json sliding_fraction)", F),
            ("Replicas one by one", members)]
