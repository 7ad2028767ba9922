"""The figures of a report page: found under ``RUN/figures/``, grouped as the paper orders them.

A figure's group and caption come from its file name: the names the analyses write
(``fit_g_tw.png``, ``contacts_yield_fraction.png``, ...) have captions saying what they show
and which figure of the paper they stand for; any other PNG is grouped by the words in its
path and captioned from its file name. Nothing is drawn here.
"""

from __future__ import annotations

import base64
from dataclasses import dataclass
from pathlib import Path

#: Subfolder of ``RUN/figures`` holding the rendered scenes (``taplab render``).
SCENES_DIR = "scenes"

#: Figures that earlier versions of ``taplab fit`` drew with the displacements multiplied by
#: (E/E_real)^(2/3), a reading since dropped (docs/aging-analysis.md). Left in an older run
#: directory, they are not shown (their names would otherwise take the raw figures' captions).
DROPPED = ("fit_g_tw_hertz.png", "fit_tau_tw_hertz.png")


@dataclass(frozen=True)
class Group:
    """A kind of figure: its key, its heading on the page and the words that place a file."""

    key: str
    heading: str
    words: tuple[str, ...]
    intro: str = ""


#: Figure groups in page order (the paper's figures first). A file goes to the first group,
#: in :data:`MATCH_ORDER`, one of whose words its relative path contains.
GROUPS: tuple[Group, ...] = (
    Group("compaction", "Compaction (the paper's Fig. 1)",
          ("compaction", "packing", "phi"),
          "Packing fraction against the number of taps: strong taps compact the pile, gentle "
          "ones should not (except very loose packs)."),
    Group("correlation", "Correlation functions g(t_w, t) (Fig. 2)",
          ("g_tw", "correlation", "corr", "dws"),
          "Synthetic multi-speckle DWS of the probing stage: the speckle correlation between "
          "the rest states after t_w and t_w + t gentle taps, with stretched-exponential fits."),
    Group("tau", "Aging time τ(t_w) (Fig. 3)",
          ("tau", "aging", "exponents"),
          "τ of each fitted g(t_w, t) against t_w, with the power law τ ~ t_w^β; the paper "
          "finds β = 1.2 ± 0.2."),
    Group("yield", "Yield fraction and the trap model",
          ("yield", "slid", "sliding", "coulomb", "omega", "p_rej", "model", "trap"),
          "F, the fraction of contacts that slide in a tap, against the tap number, and the "
          "mean-field trap model (the paper's Eqs. 3-7) fitted to it and checked against "
          "its hypotheses."),
    Group("forces", "Force distributions",
          ("force", "fn_", "ft_", "pdf", "network", "joint", "mobil"),
          "Normal and tangential contact forces of the kept rest states (the paper's Fig. 4 "
          "is the model's)."),
    Group("scenes", "Scenes", (),
          "Rendered off-screen by taplab render, clipped at mid-thickness of the cell (y), "
          "camera fixed by the cell walls."),
    Group("other", "Other figures", ()),
)
#: The order groups are matched in: the model's figures first ("fit_trap_model" and
#: "trap_exponents" belong with the trap model, not with tau or the forces).
MATCH_ORDER = ("yield", "compaction", "correlation", "tau", "forces")
SCENES = "scenes"
OTHER = "other"

#: Captions of the figures the analyses write, by file-name prefix, in page order.
KNOWN: tuple[tuple[str, str], ...] = (
    ("fit_compaction", "packing fraction φ(n) with the two compaction laws (Knight's "
                       "inverse logarithm, a stretched exponential), each fitted to and drawn "
                       "over the strong taps before the probing stage (the legend names the "
                       "taps)"),
    ("report_compaction_overview", "packing fraction against tap number from summary.json, "
                                   "one colour per stage (drawn by the report: no fitted "
                                   "compaction figure yet)"),
    ("fit_g_tw", "g(t_w, t) against t for a few t_w, with the stretched-exponential fits"),
    ("fit_tau_tw", "τ(t_w) on log-log axes with the power law τ ~ t_w^β"),
    ("fit_exponents", "α and β against φ_s, with the experiment's values"),
    ("contacts_yield_fraction", "F per tap on log-log axes: the paper's aging is F decaying "
                                "as the inverse of τ"),
    ("fit_trap_model", "DEM against the trap model: F(t_w), ω_y against the distance to the "
                       "Coulomb limit, normal-force distributions"),
    ("contacts_omega_y", "measured yield probability ω_y against the distance to the Coulomb "
                         "limit, per tap amplitude, with the exponential fit"),
    ("contacts_p_rej", "normal force and tangential ratio of the renewed contacts against "
                       "the paper's P_rej"),
    ("trap_", "the trap model on its own (taplab model)"),
    ("contacts_force_distribution", "P(f_n/<f_n>) on linear bins (log y) and logarithmic bins "
                                    "(log-log)"),
    ("contacts_mobilisation", "mobilisation of the contacts: spring k_t|ξ|/(μ f_n) against "
                              "the raw |f_t|/(μ f_n), with the Coulomb limit"),
    ("contacts_joint", "joint density of (σ_n, σ_t)/<σ_n> with the Coulomb line"),
    ("contacts_network", "coordination number and fraction of contacts at the Coulomb limit "
                         "against the tap number"),
)

#: What each rendered scene shows, appended to its caption.
SCENE_LEGENDS: dict[str, str] = {
    "pile": "beads coloured by the field named, clipped at mid-thickness to show the inside",
    "forces": "strong force network: tubes between bead centres (and to wall contacts) whose "
              "radius and colour follow f_n, drawn for f_n above the run's mean",
    "sliding": "contacts that slid during this tap (red tubes) among all contacts (grey)",
    "displacement": "bead displacements since the previous kept state, affine part removed; "
                    "arrow length and colour follow |u|",
}


@dataclass(frozen=True)
class Figure:
    """One PNG embedded in the page."""

    path: Path          # relative to the figures folder
    caption: str
    group: str          # a Group key
    data: str           # base64 of the PNG bytes

    @property
    def src(self) -> str:
        """The image as a ``data:`` URL."""
        return f"data:image/png;base64,{self.data}"


def group_of(key: str) -> Group:
    """The :class:`Group` of key ``key``."""
    for g in GROUPS:
        if g.key == key:
            return g
    raise KeyError(key)


def classify(rel: Path) -> str:
    """Group key of a figure from its path relative to the figures folder."""
    parts = [p.lower() for p in rel.parts]
    if parts and parts[0] == SCENES_DIR:
        return SCENES
    text = "/".join(parts)
    for key in MATCH_ORDER:
        if any(w in text for w in group_of(key).words):
            return key
    return OTHER


def _known(stem: str) -> tuple[int, str] | None:
    for rank, (prefix, caption) in enumerate(KNOWN):
        if stem.startswith(prefix):
            return rank, caption
    return None


def caption_of(rel: Path) -> str:
    """A caption from a figure's file name: ``force_pdf_000010`` -> ``force pdf, ... tap 10``.

    The figures the analyses write get the caption of :data:`KNOWN`; a scene gets its
    :data:`SCENE_LEGENDS` entry.
    """
    stem = rel.stem
    words = stem.replace("-", "_").split("_")
    tap = None
    if words and words[-1].isdigit() and len(words[-1]) == 6:
        tap = int(words.pop())
    text = " ".join(w for w in words if w)
    if tap is not None:
        text = f"{text}, state after tap {tap}"
    if rel.parts[0] == SCENES_DIR:
        legend = SCENE_LEGENDS.get(words[0]) if words else None
        return f"{text}: {legend}" if legend else text
    known = _known(stem)
    return known[1] if known else text


def sort_key(fig: Figure) -> tuple[int, int, str]:
    """Page order: by group, then the analyses' figures in :data:`KNOWN` order (the scenes in
    :data:`SCENE_LEGENDS` order), then path."""
    order = [g.key for g in GROUPS]
    if fig.group == SCENES:
        scenes = list(SCENE_LEGENDS)
        first = fig.path.stem.split("_")[0]
        rank = scenes.index(first) if first in scenes else len(scenes)
    else:
        known = _known(fig.path.stem)
        rank = known[0] if known else len(KNOWN)
    return (order.index(fig.group), rank, fig.path.as_posix())


def find_figures(figures_dir: Path) -> list[Figure]:
    """Every PNG under ``figures_dir`` (any depth) but :data:`DROPPED`, read, encoded and in
    page order."""
    if not figures_dir.is_dir():
        return []
    figs = []
    for png in sorted(figures_dir.rglob("*.png")):
        if png.name.startswith("."):
            continue  # temporary files of an atomic write in progress
        if png.name in DROPPED:
            continue
        rel = png.relative_to(figures_dir)
        data = base64.b64encode(png.read_bytes()).decode("ascii")
        figs.append(Figure(rel, caption_of(rel), classify(rel), data))
    return sorted(figs, key=sort_key)


def grouped(figures: list[Figure]) -> list[tuple[Group, list[Figure]]]:
    """Figures by group, in page order, empty groups left out."""
    return [(g, figs) for g in GROUPS if (figs := [f for f in figures if f.group == g.key])]
