"""Checks that a contact snapshot is what the Coulomb statistics take it for.

The fraction of contacts at the Coulomb limit rests on three assumptions: the first three
``history`` values are the tangential spring displacement of ``tangential history``, the
material (E, nu, mu) is the run's, and R* is right. Each one, when wrong, leaves a mark in
the data that these checks look for (LIGGGHTS 3.8 ``tangential_model_history.h``):

- the spring displacement is projected onto the tangent plane at every step, so it is
  perpendicular to the normal force (:func:`check_history`);
- the normal force is the Hertz spring k_n delta plus a dashpot, so its median over the
  contacts is k_n delta to a few percent even in a moving pack (:func:`check_spring`);
- the spring is truncated to mu |F_n|, so k_t |history| <= mu |F_n| on every contact whose
  normal force is elastic (:func:`check_spring`); the dump recomputes F_n at the end of the
  step, so a contact whose dashpot changes within the step may exceed it;
- the reported tangential force is the spring -k_t history plus a dashpot, mostly along
  -history, and exactly mu |F_n| on a sliding contact (:func:`check_spring`).

Each function returns a list of problems (empty when all is well), each naming the file,
snapshot, line and field of the worst contact.
"""

from __future__ import annotations

import numpy as np
from taplab.analysis.contacts import Material
from taplab.workflow.dump_text import Snapshot

#: |cos| between the history and the normal force above which a contact fails the check.
PERPENDICULAR = 0.01
#: Share of contacts allowed to fail a check (rounding of dumps written with %g).
ALLOWED = 0.01
#: Mobilisation above 1 allowed for rounding (dumps at 6 digits, the normal dashpot).
MOBILISATION_SLACK = 2e-3
#: Largest factor between the median |F_n| / (k_n delta) and 1 (the dashpot of a moving
#: pack moves it by a few %, a wrong Young's modulus by as much as the modulus is off).
NORMAL_SLACK = 1.2
#: Contacts sharing one |F_t|/|F_n| within this relative width count as sliding together.
SLIDING_WIDTH = 3e-5
#: ... when there are at least this many of them (and 1 % of the spring-only contacts).
SLIDING_MIN = 5


def _unit(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    norm = np.linalg.norm(v, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / norm[:, None], norm


def _few(bad: np.ndarray, total: int) -> bool:
    return int(bad.sum()) <= max(1, int(ALLOWED * total))


def check_history(snap: Snapshot) -> list[str]:
    """The first three history values must be perpendicular to the normal force."""
    c = snap.columns
    if "history" not in c or c["history"].shape[1] < 3 or "force_normal" not in c:
        return []
    h = np.asarray(c["history"][:, :3], float)
    hu, hn = _unit(h)
    nu, fn = _unit(np.asarray(c["force_normal"], float))
    use = (hn > 0) & (fn > 0)
    if not use.any():
        return []
    cos = np.abs(np.sum(hu * nu, 1))
    bad = use & (cos > PERPENDICULAR)
    if _few(bad, int(use.sum())):
        return []
    k = int(np.argmax(np.where(use, cos, -1)))
    return [f"{snap.where(k, 'history')}: the history is not a tangential displacement: it "
            f"is at {np.degrees(np.arccos(min(cos[k], 1.0))):.1f} deg from the normal force "
            f"on this line (not 90), and on {int(bad.sum())} of {int(use.sum())} contacts "
            "more than 0.6 deg off; the first three history values of LIGGGHTS' tangential "
            "history are. The keywords or the history size given are not the compute's"]


def check_spring(snap: Snapshot, material: Material, r_eff: np.ndarray, slack: float = 0.0
                 ) -> list[str]:
    """The normal force, the spring and the tangential force against the material given.

    Parameters
    ----------
    snap
        Pair or wall snapshot with ``force_normal``, ``delta``; ``history`` and
        ``force_tangential`` for the spring checks.
    material
        The material given (E, nu, mu).
    r_eff
        R* of each contact.
    slack
        Extra relative allowance on the stiffnesses (an estimated R* is high by up to twice
        this).
    """
    c = snap.columns
    if "force_normal" not in c or "overlap" not in c or not len(snap):
        return []
    problems = []
    overlap = np.asarray(c["overlap"], float)
    kn, kt = material.stiffness(overlap, r_eff)
    fn = np.linalg.norm(np.asarray(c["force_normal"], float), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = fn / (kn * overlap)
    use = np.isfinite(q) & (overlap > 0)
    if use.sum() >= 5:
        seen = float(np.median(q[use]))
        if not 1 / NORMAL_SLACK < seen < NORMAL_SLACK:
            k = int(np.flatnonzero(use)[0])
            problems.append(
                f"{snap.where(k, 'force_normal')}: |F_n| is {seen:.3g} times k_n delta "
                f"(median of {int(use.sum())} contacts; Hertz: k_n = 4/3 Y* sqrt(R* delta), "
                "plus a dashpot): --youngs-modulus or --poisson are not the run's, or the "
                "columns are not what the keywords say")
            return problems
    if "history" not in c:
        return problems
    h = np.asarray(c["history"][:, :3], float)
    hu, hn = _unit(h)
    with np.errstate(invalid="ignore", divide="ignore"):
        mob = kt * hn / (material.friction * fn)
    # the dump recomputes F_n with the end-of-step velocities, the spring was truncated with
    # the half-step ones: only contacts whose F_n is elastic within 1 % bound the spring
    elastic = use & (np.abs(q - 1.0) < 0.01)
    over = elastic & (mob > 1.0 + MOBILISATION_SLACK + 2.0 * slack)
    gross = elastic & ~(mob <= 1.1 + 2.0 * slack)  # no rounding reaches this, nor does NaN
    if gross.any() or not _few(over, int(elastic.sum())):
        worst = np.where(gross | over, np.nan_to_num(mob, nan=np.inf), -1.0)
        k = int(np.argmax(worst))
        problems.append(
            f"{snap.where(k, 'history')}: k_t |history| is {mob[k]:.4g} mu |F_n| on this line "
            f"and above mu |F_n| on {int(over.sum())} of {int(elastic.sum())} contacts at rest,"
            " but LIGGGHTS truncates the spring at mu |F_n|: --friction (or --poisson) is not "
            "the run's, or the history columns are not the tangential spring")
    if "force_tangential" not in c:
        return problems
    tu, ft = _unit(np.asarray(c["force_tangential"], float))
    both = (ft > 0) & (hn > 0)
    if both.sum() < 20:
        return problems
    cos = -np.sum(tu * hu, 1)
    along = both & (cos > 0.5)
    if along.sum() < 0.25 * both.sum():
        k = int(np.flatnonzero(both)[0])
        problems.append(
            f"{snap.where(k, 'history')}: the tangential force is along -history on only "
            f"{int(along.sum())} of {int(both.sum())} contacts (F_t = -k_t history + a "
            "dashpot): the history columns are not the tangential spring")
        return problems
    spring = both & (cos > 1 - 1e-6) & (fn > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = ft / fn
    mu_seen = _sliding_friction(ratio[spring])
    if mu_seen and not any(abs(m / material.friction - 1) < 1e-3 for m in mu_seen):
        k = int(np.nanargmin(np.where(spring, np.abs(ratio / mu_seen[0] - 1), np.nan)))
        problems.append(
            f"{snap.where(k, 'force_tangential')}: contacts slide at |F_t| / |F_n| = "
            f"{', '.join(f'{m:.5g}' for m in mu_seen)} (a sliding contact has |F_t| = mu |F_n| "
            f"exactly), not at --friction {material.friction:g}")
    return problems


def _sliding_friction(ratio: np.ndarray) -> list[float]:
    """Values of |F_t|/|F_n| shared by many contacts to the dump's precision (sliding ones)."""
    r = np.sort(ratio[np.isfinite(ratio) & (ratio > 0)])
    if len(r) < SLIDING_MIN:
        return []
    count = np.searchsorted(r, r * (1 + SLIDING_WIDTH), side="right") - np.arange(len(r))
    need = max(SLIDING_MIN, int(0.01 * len(r)))
    found: list[float] = []
    for k in np.argsort(-count, kind="stable"):
        if count[k] < need:
            break
        value = float(np.median(r[k:k + count[k]]))
        if all(abs(value / f - 1) > 10 * SLIDING_WIDTH for f in found):
            found.append(value)
    return found
