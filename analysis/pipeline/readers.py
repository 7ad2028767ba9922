"""What the pipeline reads from a run (:class:`~taplab.workflow.rundata.RunData`), turned into
the physics modules' types: the bead material, contact states, rest states, the model inputs.

The physics modules (:mod:`taplab.analysis.contacts`, ``yields``, ``aging``,
``model_compare``) take arrays and never open a run; this is where a run becomes those arrays.
"""

from __future__ import annotations

import numpy as np
from taplab.analysis.aging import RestState
from taplab.analysis.contacts import Material
from taplab.analysis.model_compare import DEMContacts
from taplab.analysis.yields import ContactState
from taplab.workflow.errors import DataError, InputError
from taplab.workflow.layout import state_key
from taplab.workflow.rundata import RunData, StateView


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
