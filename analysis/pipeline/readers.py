"""What the pipeline reads from a run (:class:`~taplab.workflow.rundata.RunData`), turned into
the physics modules' types: the bead material, contact states, rest states, the model inputs,
the loaded layer.

The physics modules (:mod:`taplab.analysis.contacts`, ``yields``, ``aging``,
``model_compare``) take arrays and never open a run; this is where a run becomes those arrays.
"""

from __future__ import annotations

import numpy as np
from taplab.analysis.aging import RestState
from taplab.analysis.contacts import Material
from taplab.analysis.lid_layer import NO_OVERBURDEN, LoadedLayer, by_rule, measure
from taplab.analysis.model_compare import DEMContacts
from taplab.analysis.yields import ContactState
from taplab.workflow import overburden
from taplab.workflow.errors import DataError, InputError
from taplab.workflow.layout import state_key
from taplab.workflow.rundata import RunData, StateView
from taplab.workflow.scene import Cell


def material(run: RunData, tap: int | None = None) -> Material:
    """The bead material of a run, from ``scene.beads`` of its parameters.

    With ``tap``, the modulus is the one of the stage that state belongs to (a stage may
    run at its own modulus: :meth:`~taplab.workflow.rundata.RunData.modulus_at`).

    Raises
    ------
    InputError
        When the parameters lack the Young's modulus, Poisson ratio or friction.
    """
    e, nu, mu = run.material_params()
    return Material(run.modulus_at(tap) if tap is not None else e, nu, mu)


def contact_state(state: StateView, period: np.ndarray | None = None) -> ContactState:
    """What the yield detector needs from one kept state (particles, pairs, walls, box).

    Raises
    ------
    DataError
        When the state lacks particle ids, positions or radii, or pair contacts.
    """
    p = state.columns("particles")
    if p is None or not {"id", "position", "radius"} <= set(p):
        raise DataError(f"{state.filename}: {state.where}: particles lack id, position or "
                        "radius")
    pairs = state.columns("pairs")
    if pairs is None:
        raise DataError(f"{state.filename}: {state.where} has no pairs group")
    return ContactState(p["id"], p["position"], p["radius"], pairs, state.columns("walls"),
                        state.box(), period)


def rest_states(run: RunData) -> list[RestState]:
    """The particles of every kept rest state, sorted by tap, each sorted by id.

    Raises
    ------
    DataError
        When a state lacks ``particles/id`` or ``position``, or its shapes disagree.
    """
    states = []
    for s in run.iter_states():
        where = f"{run.layout.h5}: snapshot /{state_key(s.key)}"
        if not s.is_group("particles"):
            raise DataError(f"{where}: no particles group")
        for need in ("id", "position"):
            if f"particles/{need}" not in s:
                raise DataError(f"{where}: particles/{need} missing")
        ids = np.asarray(s.read("particles/id"), dtype=np.int64)
        pos = np.asarray(s.read("particles/position"), dtype=float)
        if pos.shape != (len(ids), 3):
            raise DataError(f"{where}: position shape {pos.shape} for {len(ids)} ids")
        rad = s.get("particles/radius")
        rad = np.full(len(ids), np.nan) if rad is None else np.asarray(rad, dtype=float)
        order = np.argsort(ids, kind="stable")
        states.append(RestState(s.tap, s.stage, ids[order], pos[order], rad[order], s.box()))
    states.sort(key=lambda st: st.tap)
    return states


def dem_contacts(run: RunData, stage: str) -> tuple[DEMContacts | None, list[str]]:
    """Collect the trap model's inputs of the probing stage from a run ``taplab analyze`` read.

    ``F`` per tap is ``/taps/sliding_fraction`` (lost + slid over the contacts before the
    tap: the model's F, whose contacts are renewed, not created) of the stage's taps
    (``t_w`` = gentle taps before it),
    counted on ``/taps/n_contacts`` contacts when recorded, else on the mean
    number of pair contacts of the kept states. The per-depth statistics are read from
    ``/analysis/yields`` (``depth_edges``, ``n_in_bin``, ``n_yielded``, ``rho_rej``,
    ``rho_initial``, ``rej_ratio``) and the force histograms from ``/analysis/forces``
    (``edges``, ``t_w``, ``counts``), with ``sigma0`` and ``mu`` as attributes of
    ``/analysis``; what is missing is reported in the returned messages.
    """
    taps = run.taps
    msgs: list[str] = []
    column = "sliding_fraction"
    if column not in taps or "index" not in taps or "stage" not in taps:
        return None, ["/taps/sliding_fraction missing: run `taplab analyze` first"]
    st = np.asarray(taps["stage"]) == stage
    idx = np.asarray(taps["index"], dtype=float)[st]
    F = np.asarray(taps[column], dtype=float)[st]
    order = np.argsort(idx)
    idx, F = idx[order], F[order]
    tw = idx - idx[0]
    ok = np.isfinite(F)
    if np.any(F[ok] > 1):
        # a run analysed before the fraction counted each old contact once
        raise DataError(f"{run.layout.h5}: /taps/{column} exceeds 1 (max {np.nanmax(F):.3g}): "
                        "it was written by an older taplab analyze; run taplab analyze again")
    if ok.sum() < 3:
        return None, [f"only {int(ok.sum())} taps of stage {stage!r} with a sliding fraction"]
    if "n_contacts" in taps:
        n = np.asarray(taps["n_contacts"], dtype=float)[st][order]
    else:
        counts = [len(s.read("pairs/id_i")) for s in run.iter_states() if "pairs/id_i" in s]
        if counts:
            n = np.full(len(F), float(np.mean(counts)))
            msgs.append("F counted on the mean number of pair contacts of the kept states")
        else:
            n = np.full(len(F), 1000.0)
            msgs.append("number of contacts unknown: F errors assume 1000 contacts per tap")
    an = run.group("analysis")
    attrs = an.attrs if an is not None else {}
    y = an.group("yields") if an is not None else None
    fgrp = an.group("forces") if an is not None else None
    kw = {}
    if y is not None and "depth_edges" in y:
        kw = dict(depth_edges=y.read("depth_edges"), n_in_bin=y.get("n_in_bin"),
                  n_yielded=y.get("n_yielded"), rho_rej=y.get("rho_rej"),
                  rho_initial=y.get("rho_initial"), rej_ratio=y.get("rej_ratio"))
    else:
        msgs.append("/analysis/yields missing: omega_y(u) and rho_rej(u) not available")
    if fgrp is not None and "edges" in fgrp:
        kw.update(force_edges=fgrp.read("edges"), force_tw=fgrp.get("t_w"),
                  force_counts=fgrp.get("counts"))
    sigma0 = float(attrs.get("sigma0", 1.0))
    mu = float(attrs.get("mu", 1.0))
    if "mu" not in attrs:
        msgs.append("friction coefficient not recorded under /analysis: mu = 1 assumed")
    try:
        c = DEMContacts(tw=tw[ok], F=F[ok], n_contacts=n[ok], sigma0=sigma0, mu=mu, **kw)
    except InputError as exc:
        msgs.append(f"contact statistics unusable: {exc}")
        c = DEMContacts(tw=tw[ok], F=F[ok], n_contacts=n[ok], sigma0=sigma0, mu=mu)
    return c, msgs


#: The layer's thickness in runs recorded without it: the key's default.
LID_LAYER_DIAMETERS = Cell.lid_layer_diameters


def sorted_state(run: RunData, tap: int) -> tuple[np.ndarray, np.ndarray]:
    """Bead ids (ascending) and positions (m) of the kept state after ``tap``."""
    state = run.state(tap)
    ids = np.asarray(state.read("particles/id"))
    order = np.argsort(ids)
    return ids[order], np.asarray(state.read("particles/position"))[order]


def loaded_beads(run: RunData, tap: int) -> np.ndarray | None:
    """Which beads carried the overburden in the kept state after ``tap``, in ascending id
    order (:func:`sorted_state`'s); ``None`` for a state recorded without the column."""
    state = run.state(tap)
    loaded = state.get("particles/loaded")
    if loaded is None:
        return None
    ids = np.asarray(state.read("particles/id"))
    return np.asarray(loaded)[np.argsort(ids)] != 0


def loaded_layer(run: RunData, probe_stage: str | None) -> tuple[LoadedLayer | None, str]:
    """The loaded layer when ``probe_stage``'s first tap starts (:mod:`taplab.analysis.lid_layer`).

    Each kept state names the beads loaded in the tap it ends (``particles/loaded``): the state
    before the probe, or, when the probe's first tap re-selects them (a strong probe), the state
    after that tap; they are seen where the state before the probe has them. In states recorded
    without that column they follow from the decks' rule: the layer is chosen from the prepared
    pile (tap 0) when the run kept it (``lid_reselect = false``, and every run recorded before
    the key) or had no strong tap up to the probe's first, else from the pile before the last
    strong tap up to it (the probe's own first tap, when the probe is a strong stage). A strong
    stage whose first tap follows a modulus ramp re-selects from the re-settled pile, which no
    kept state holds: for the rule the state after the tap before stands for it (the shipped
    protocols ramp only before null stages).

    Returns
    -------
    layer, why
        ``None`` and :data:`~taplab.analysis.lid_layer.NO_OVERBURDEN` when the run has no
        overburden; ``None`` and the reason when its parameters do not record it, there is no
        such stage, or a kept state the answer needs is missing (the state before the probe;
        without its column, the state the layer was chosen from); else the layer and ``""``.
    """
    scene = run.params.get("scene")
    beads = scene.get("beads") if isinstance(scene, dict) else None
    lid = scene.get("lid_pressure_pa") if isinstance(scene, dict) else None
    d = beads.get("diameter_m") if isinstance(beads, dict) else None
    if not isinstance(lid, (int, float)) or not isinstance(d, (int, float)):
        return None, "the run's parameters do not record the overburden and the bead diameter"
    if lid == 0:
        return None, NO_OVERBURDEN
    cell = run.params.get("inputs", {}).get("scene", {}).get("cell", {})
    taps = run.taps
    index = np.asarray(taps.get("index", []), dtype=int)
    stage = np.asarray(taps.get("stage", [])).astype(str)
    if probe_stage is None or index.shape != stage.shape:
        return None, "no probing stage in the tap table"
    probe = index[stage == probe_stage]
    if probe.size == 0:
        return None, f"no {probe_stage} taps"
    first = int(probe.min())
    strong = index[np.isin(stage, overburden.RESELECTING_KINDS) & (index <= first)]
    reselected = bool(cell.get("lid_reselect", False)) and strong.size > 0  # absent: before it
    chosen = int(strong.max()) - 1 if reselected else 0
    kept = set(run.kept_taps())
    if first - 1 not in kept:
        return None, f"no kept state after tap {first - 1} to read the loaded layer from"
    try:
        ids, pos = sorted_state(run, first - 1)
        # a strong probe's own first tap re-selects: the group dumped before it is the old
        # one, the group that tap loaded is dumped with the state after it
        own = reselected and int(strong.max()) == first
        group_at = first if own else first - 1
        loaded = loaded_beads(run, group_at) if group_at in kept else None
        source = "dumped"
        if loaded is None:  # recorded before the column: the rule
            if chosen not in kept:
                return None, f"no kept state after tap {chosen} to read the loaded layer from"
            ids0, pos0 = sorted_state(run, chosen)
            thickness = float(cell.get("lid_layer_diameters", LID_LAYER_DIAMETERS)) * float(d)
            loaded, source = by_rule(ids0, pos0[:, 2], thickness, ids), "rule"
    except DataError as exc:  # a state linking to a segment file that is gone
        return None, str(exc)
    layer = measure(ids, pos[:, 2], loaded, float(d), reselected, chosen, source)
    if layer is None:
        return None, f"no bead carries the overburden in the state after tap {first - 1}"
    return layer, ""
