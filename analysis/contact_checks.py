"""Checks that a contact snapshot is what the Coulomb statistics take it for.

The fraction of contacts at the Coulomb limit rests on three assumptions: the first three
``history`` values are the tangential spring displacement of ``tangential history``, the
material (E, nu, mu) is the run's, and R* is right. Each check below refuses only what the
data prove wrong. What LIGGGHTS' own contact model adds to the Hertz spring is not a wrong
material: the normal dashpot (any restitution below 1, and beads pushed apart as they grow
under ``fix adapt`` feel it on every contact), and cohesion where a model has it. What a
snapshot holds, from LIGGGHTS 3.8 (``normal_model_hertz.h``, ``tangential_model_history.h``,
``compute_pair_gran_local.cpp``):

- F_n = k_n delta - gamma_n v_n, the Hertz spring k_n = 4/3 Y* sqrt(R* delta) less a dashpot
  on the normal relative velocity (v_n > 0 when the beads separate), which the dump does
  not hold. In a moving pack the ratio |F_n| / (k_n delta) is therefore anything (0.68-0.72
  in the median of the damped, growing golden pack, where the dashpot even pulls some
  contacts together), and proves nothing by itself.
- The compute writes the forces of an evaluation of its own (the history is not updated in
  it), and in that evaluation the spring is capped at mu |F_n| *of the F_n it writes*: a
  contact with k_t |history| > mu |F_n| is written with |F_t| = mu |F_n| exactly and F_t
  along -history ("capped"); every other contact has k_t |history| <= mu |F_n|. Both hold
  whatever the dashpot, the growth or the history's past, and the capped contacts are known
  without the material (their |F_t| / |F_n| is mu to the dump's 6 digits).
- The spring displacement is projected onto the tangent plane at every step, so it is
  perpendicular to the normal force.

The checks:

- :func:`check_history`: the history is perpendicular to the normal force.
- :func:`check_spring`, the tangential cap. With k_t computed from the material given equal
  to s times the run's, the capped contacts have k_t |history| / (mu |F_n|) >= s and the
  others <= s, so the data bound s from both sides; s = 1 outside those bounds proves E, nu
  or mu wrong (too stiff: uncapped contacts above the cap; too soft: capped contacts below
  it). The bounds are used only in a snapshot with at least :data:`SLIDING_MIN` capped
  contacts: they show that the cap is mu |F_n| of the force written (with a cohesion model
  that leaves it out of the cap, none are). A share :data:`CAP_ALLOWED` of contacts may fall
  on the wrong side: a dump written by ``run 0`` right after a ``fix adapt`` step shows a
  few contacts across the periodic boundary that LIGGGHTS' last step did not see, with a
  history and a force that do not fit (2 % of the contacts of tests/data/contacts
  ``poly.in`` state 2, 3 % in a 150-bead variant of ``damped.in`` adapting every 100
  steps), where a wrong modulus puts most of them there (an E 10x too high: 96-99 % of the
  uncapped contacts of the damped golden pack).
- :func:`check_spring`, the normal spring at rest. A contact at rest (v_n = 0) has
  F_n = k_n delta exactly, so over the contacts at rest |F_n| / (k_n delta) is one value, the
  run's Y* over the one given. Contacts sharing one value to :data:`REST_WIDTH` are taken as
  at rest when they are at least :data:`REST_SHARE` of the snapshot: in a moving pack the
  dashpot spreads the values (at most 4 of ~200 contacts of the damped golden pack share one
  within 1e-3 while it grows; 101 of 249 once it has settled), cohesion spreads them at rest
  too. A value off 1 by more than :data:`NORMAL_TOLERANCE` proves E or nu wrong.
- :func:`check_spring`, the tangential force: it is the spring -k_t history plus a dashpot,
  so it runs along -history on most contacts, and contacts that slide share |F_t| / |F_n| =
  mu exactly (a friction other than the one given is proven when many share another value).

Each check gives a list of problems (empty when all is well), each naming the file,
snapshot, line and field of the worst contact; :func:`spring_check` says too which of the
cap and rest rules the snapshot let it apply (a snapshot with neither capped contacts nor
contacts at rest cannot tell a wrong E or nu, and the survey says so).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from taplab.analysis.contacts import Material
from taplab.workflow.dump_text import Snapshot

#: |cos| between the history and the normal force above which a contact fails the check.
PERPENDICULAR = 0.01
#: Share of contacts allowed to fail the history check (rounding of dumps written with %g).
ALLOWED = 0.01
#: Mobilisation beyond the cap allowed for rounding (dumps at 6 digits).
MOBILISATION_SLACK = 2e-3
#: Share of contacts (and at least :data:`CAP_MIN_OUTLIERS`) allowed on the wrong side of
#: the cap: 2 % were seen in a ``run 0`` dump after a fix adapt step (module docstring).
CAP_ALLOWED = 0.10
#: Contacts on the wrong side of the cap always allowed, in a small snapshot.
CAP_MIN_OUTLIERS = 2
#: |F_t| / (mu |F_n|) within this of 1, with F_t along -history, is a capped contact (the
#: ratio of two vectors written with 6 digits is good to ~1e-5).
CAP_WIDTH = 3e-5
#: 1 - cos between F_t and -history below which they are parallel (rounding: ~1e-10).
PARALLEL = 1e-6
#: Relative width within which contacts at rest share |F_n| / (k_n delta).
REST_WIDTH = 1e-3
#: Share of the contacts (and at least :data:`REST_MIN`) that must share one value of
#: |F_n| / (k_n delta) for it to count as the contacts at rest.
REST_SHARE = 0.2
#: See :data:`REST_SHARE`.
REST_MIN = 10
#: Largest |value - 1| of the contacts at rest accepted (1.0001 on both settled golden packs).
NORMAL_TOLERANCE = 0.01
#: Contacts sharing one |F_t|/|F_n| within this relative width count as sliding together.
SLIDING_WIDTH = 3e-5
#: ... when there are at least this many of them (and 1 % of the spring-only contacts); as
#: many capped contacts are needed for the cap bounds.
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
    """The problems :func:`spring_check` finds (see there)."""
    return spring_check(snap, material, r_eff, slack).problems


@dataclass(frozen=True)
class SpringCheck:
    """What :func:`spring_check` found, and which rules the snapshot let it apply.

    Attributes
    ----------
    problems
        The problems found, empty when the data agree with the material.
    tested
        The rules that had the contacts they need: ``"cap"`` (at least :data:`SLIDING_MIN`
        capped contacts bound k_t from both sides) and ``"rest"`` (contacts at rest give
        Y*). Without either, E and nu were not tested: the snapshot cannot tell them.
    """

    problems: list[str]
    tested: tuple[str, ...]


def spring_check(snap: Snapshot, material: Material, r_eff: np.ndarray, slack: float = 0.0
                 ) -> SpringCheck:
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

    Returns
    -------
    SpringCheck
        The problems found (module docstring) and the rules applied.
    """
    c = snap.columns
    if "force_normal" not in c or "overlap" not in c or not len(snap):
        return SpringCheck([], ())
    overlap = np.asarray(c["overlap"], float)
    kn, kt = material.stiffness(overlap, r_eff)
    fn = np.linalg.norm(np.asarray(c["force_normal"], float), axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        q = fn / (kn * overlap)
    problems, at_rest = _check_rest(snap, material, np.where(overlap > 0, q, np.nan), slack)
    tested = ("rest",) if at_rest else ()
    if "history" not in c or "force_tangential" not in c:
        return SpringCheck(problems, tested)
    hu, hn = _unit(np.asarray(c["history"][:, :3], float))
    tu, ft = _unit(np.asarray(c["force_tangential"], float))
    both = (ft > 0) & (hn > 0)
    cos = -np.sum(tu * hu, 1)
    if both.sum() >= 20:
        along = both & (cos > 0.5)
        if along.sum() < 0.25 * both.sum():
            k = int(np.flatnonzero(both)[0])
            problems.append(
                f"{snap.where(k, 'history')}: the tangential force is along -history on only "
                f"{int(along.sum())} of {int(both.sum())} contacts (F_t = -k_t history + a "
                "dashpot): the history columns are not the tangential spring")
            return SpringCheck(problems, tested)
    cap, capped = _check_cap(snap, material, kt * hn, fn, ft, both & (cos > 1 - PARALLEL), slack)
    problems += cap
    tested = (("cap",) if capped else ()) + tested
    spring = both & (cos > 1 - PARALLEL) & (fn > 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = ft / fn
    mu_seen = _sliding_friction(ratio[spring])
    if mu_seen and not any(abs(m / material.friction - 1) < 1e-3 for m in mu_seen):
        k = int(np.nanargmin(np.where(spring, np.abs(ratio / mu_seen[0] - 1), np.nan)))
        problems.append(
            f"{snap.where(k, 'force_tangential')}: contacts slide at |F_t| / |F_n| = "
            f"{', '.join(f'{m:.5g}' for m in mu_seen)} (a sliding contact has |F_t| = mu |F_n| "
            f"exactly), not at --friction {material.friction:g}")
    return SpringCheck(problems, tested)


def _check_rest(snap: Snapshot, material: Material, q: np.ndarray, slack: float
                ) -> tuple[list[str], bool]:
    """The contacts at rest, if the snapshot shows them, against the Hertz spring given;
    and whether it shows them."""
    use = np.flatnonzero(np.isfinite(q) & (q > 0))
    need = max(REST_MIN, int(np.ceil(REST_SHARE * len(use))))
    if len(use) < need:
        return [], False
    value, members = _largest_group(q[use], REST_WIDTH)
    if len(members) < need:
        return [], False
    # an estimated R* (high by up to 2 slack) puts |F_n| / (k_n delta) low by up to slack
    if abs(value - 1.0) <= NORMAL_TOLERANCE + slack:
        return [], True
    k = int(use[members[0]])
    return [f"{snap.where(k, 'force_normal')}: {len(members)} of {len(use)} contacts share "
            f"|F_n| = {value:.4g} k_n delta (within {REST_WIDTH:g}): they are at rest, where "
            "LIGGGHTS' normal force is the Hertz spring alone (k_n = 4/3 Y* sqrt(R* delta), "
            "Y* = E / (2 (1 - nu^2)); the dashpot acts only on moving contacts and spreads "
            f"the ratio), so the run's Y* is {value:.4g} times the one given: "
            "--youngs-modulus or --poisson are not the run's (at --poisson "
            f"{material.poisson_ratio:g} its E is {value * material.youngs_modulus:.4g} Pa), "
            "or the columns are not what the keywords say"], True


def _check_cap(snap: Snapshot, material: Material, spring: np.ndarray, fn: np.ndarray,
               ft: np.ndarray, parallel: np.ndarray, slack: float) -> tuple[list[str], bool]:
    """The spring k_t |history| against the cap mu |F_n| that LIGGGHTS applied (docstring);
    and whether enough contacts are capped to bound it."""
    mu = material.friction
    with np.errstate(invalid="ignore", divide="ignore"):
        mob = spring / (mu * fn)
        share = ft / (mu * fn)
    ok = np.isfinite(mob) & (fn > 0)
    capped = ok & parallel & (np.abs(share - 1.0) <= CAP_WIDTH)
    n_capped = int(capped.sum())
    if n_capped < SLIDING_MIN:
        return [], False
    free = ok & ~capped
    problems = []
    tail = ("(k_t = 8 G* sqrt(R* delta), G* = E / (4 (2 - nu) (1 + nu))): --youngs-modulus or "
            "--poisson (or --friction) is not the run's, or the history columns are not the "
            "tangential spring")
    over = free & (mob > (1.0 + MOBILISATION_SLACK) * (1.0 + 2.0 * slack))
    if over.sum() > _outliers(int(free.sum())):
        k = int(np.argmax(np.where(over, mob, -np.inf)))
        low = float(np.quantile(mob[free], 1.0 - CAP_ALLOWED))
        problems.append(
            f"{snap.where(k, 'history')}: k_t |history| is above mu |F_n| on {int(over.sum())}"
            f" of {int(free.sum())} contacts written with |F_t| below mu |F_n| ({mob[k]:.4g} "
            f"mu |F_n| on this line), but LIGGGHTS caps the spring at mu |F_n| of the force "
            f"it writes, as its {n_capped} contacts at |F_t| = mu |F_n| show: the k_t of the "
            f"material given is at least {low:.3g} times the run's " + tail)
    under = capped & (mob < 1.0 - MOBILISATION_SLACK)
    if under.sum() > _outliers(n_capped):
        k = int(np.argmin(np.where(under, mob, np.inf)))
        high = float(np.quantile(mob[capped], CAP_ALLOWED))
        problems.append(
            f"{snap.where(k, 'history')}: k_t |history| is below mu |F_n| on {int(under.sum())}"
            f" of the {n_capped} contacts written with |F_t| = mu |F_n| ({mob[k]:.4g} mu |F_n| "
            "on this line), but LIGGGHTS writes |F_t| = mu |F_n| only where the spring exceeds "
            f"the cap: the k_t of the material given is at most {high:.3g} times the run's "
            + tail)
    return problems, True


def _outliers(n: int) -> int:
    return max(CAP_MIN_OUTLIERS, int(CAP_ALLOWED * n))


def _windows(values: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """Sorted values and, for each, how many sorted values lie within ``width`` above it."""
    r = np.sort(values)
    return r, np.searchsorted(r, r * (1 + width), side="right") - np.arange(len(r))


def _largest_group(values: np.ndarray, width: float) -> tuple[float, np.ndarray]:
    """The median of the largest group of positive values within ``width`` (relative) of
    each other, and the indices of its members into ``values``."""
    order = np.argsort(values, kind="stable")
    r, count = _windows(values, width)
    k = int(np.argmax(count))
    return float(np.median(r[k:k + count[k]])), order[k:k + count[k]]


def _sliding_friction(ratio: np.ndarray) -> list[float]:
    """Values of |F_t|/|F_n| shared by many contacts to the dump's precision (sliding ones)."""
    r, count = _windows(ratio[np.isfinite(ratio) & (ratio > 0)], SLIDING_WIDTH)
    if len(r) < SLIDING_MIN:
        return []
    need = max(SLIDING_MIN, int(0.01 * len(r)))
    found: list[float] = []
    for k in np.argsort(-count, kind="stable"):
        if count[k] < need:
            break
        value = float(np.median(r[k:k + count[k]]))
        if all(abs(value / f - 1) > 10 * SLIDING_WIDTH for f in found):
            found.append(value)
    return found
