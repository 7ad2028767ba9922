"""Yield events between two rest states: contacts lost, created and slid by a tap.

Between the rest state before a tap and the one after it, every contact of the first state is
either *lost* (gone after the tap), *slid* (still there, but its tangential spring changed by
more than the relative motion of the two surfaces can explain elastically) or kept; contacts
of the second state that were not in the first are *created*. The yield fraction of the tap is
``F = (lost + slid) / n_before``, the fraction of the contacts present before the tap that
yielded: each old contact counted once, so F <= 1 (the trap model's F). Created contacts are
counted apart, ``created / n_after``.

Besides the relative threshold below, a contact's slip is also given in metres (the spring
change the fitted motion leaves unexplained): ``fraction_by_slip_m`` counts the old contacts
that were lost or slipped by more than an absolute length, a measure that does not move with
the softened modulus (the spring's Coulomb range shrinks as E^(-2/3)).

How a slide is told from an elastic change
------------------------------------------
LIGGGHTS' tangential spring (``history``) integrates the relative tangential velocity of the
two contact points and is truncated at the Coulomb limit. Without a slide, its change between
two rest states equals the relative tangential displacement of the contact points,
``P_t (dx_i - dx_j) + (r_i dtheta_i + r_j dtheta_j) x n`` (n from i to j, P_t the projector
on the tangent plane); a slide removes the excess. Translations dx come from the particle
positions. Rotations dtheta are not in a dump, so they are fitted: 3 unknowns per particle
against 2 equations per contact (about 6 contacts per particle), by sparse least squares,
repeated with the contacts that slid down-weighted until the set of slid contacts stops
changing. The *slip* of a
contact is the part of its spring change that the fitted motion does not explain.

A contact slid when its slip exceeds ``tolerance * mu |F_n| / k_t``: the fraction
``tolerance`` of the spring's whole elastic range (the spring length at the Coulomb limit),
so the test is the same on stiff and soft, loaded and light contacts. On an elastic load and
unload of a settled pack the slip of every contact stays below 4e-5 of that range (the
linearised rotations and the 12 digits of the dump), so the default 1e-2 leaves a margin of
~250 while still counting a slide that moves the tangential force by 1 % of its bound.
Positions must be written with >= 11 significant digits for this (LIGGGHTS' default ``%g``
gives 6, i.e. 0.1 nm on a 1 mm box: the size of the whole spring of a 45 um bead).

Validity: the rotations are linearised. A finite rotation theta moves a contact point by an
extra ~ r theta^2 / 4 in the tangent plane, which the fit cannot represent; contacts where
that exceeds the slip threshold are counted in ``n_uncertain`` (their verdict may be a false
slide). For 45 um beads at E = 1e8 Pa the threshold is ~1e-12 m, so the classification is
clean while beads turn by less than ~4e-4 rad (rolling by < ~10 nm) between the two states,
as in gentle taps; after a strong tap the slid count is an upper bound.
"""


from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from taplab.analysis import slip_fit
from taplab.analysis.contact_state import ContactState, pair_keys, wall_keys
from taplab.analysis.contacts import Material
from taplab.workflow.errors import InputError

__all__ = ["SLIP_THRESHOLDS_M", "SLIP_TOLERANCE", "ContactState", "YieldEvents",
           "detect_yields", "pair_keys", "threshold_key", "wall_keys"]

#: Slip, in units of the spring length at the Coulomb limit mu |F_n| / k_t, above which a
#: contact slid (see the module docstring for the measured noise floor).
SLIP_TOLERANCE = 1e-2

#: Absolute slips (m) at which the fraction of yielded contacts is also reported: 0.1 nm
#: (above the kinematic noise of a dumped state, ~1e-12 m), 1 nm, and 10 nm (the rms
#: displacement at which the speckle decorrelates, 6-12 nm).
SLIP_THRESHOLDS_M: tuple[float, ...] = (1e-10, 1e-9, 1e-8)


def threshold_key(length_m: float) -> str:
    """The JSON key of an absolute slip threshold, e.g. ``"1e-09"``."""
    return f"{length_m:.0e}"

@dataclass
class YieldEvents:
    """Contacts lost, created and slid between two rest states (pairs, then walls).

    Masks are aligned with the contacts of the state they refer to: ``lost`` and ``slid_before``
    with the state before (pairs first, then walls), ``created`` and ``slid`` with the state
    after. ``slip`` is in units of the spring length at the Coulomb limit, ``slip_m`` in
    metres (NaN when lost).
    """

    n_before: int
    n_after: int
    n_pairs_before: int
    n_pairs_after: int
    lost: np.ndarray
    created: np.ndarray
    slid_before: np.ndarray
    slid: np.ndarray
    slip: np.ndarray
    tolerance: float
    n_fit_iterations: int
    n_uncertain: int = 0
    max_rotation: float = 0.0
    slip_m: np.ndarray | None = None

    @property
    def yielded_before(self) -> np.ndarray:
        """Contacts of the state before that yielded (lost or slid)."""
        return self.lost | self.slid_before

    @property
    def renewed_after(self) -> np.ndarray:
        """Contacts of the state after that were renewed by the tap (created or slid)."""
        return self.created | self.slid

    @property
    def yield_fraction(self) -> float:
        """F = (lost + slid) / contacts before: the fraction of the old contacts that yielded.

        This is the model's F = int P omega_y (each old contact counted once), <= 1. The
        contacts a tap created are counted apart (:attr:`created_fraction`).
        """
        if self.n_before == 0:
            return float("nan")
        return float(self.yielded_before.sum()) / self.n_before

    @property
    def created_fraction(self) -> float:
        """Contacts the tap created, over the contacts after it."""
        if self.n_after == 0:
            return float("nan")
        return float(self.created.sum()) / self.n_after

    def fraction_by_slip_m(self, thresholds: tuple[float, ...] = SLIP_THRESHOLDS_M
                           ) -> dict[str, float]:
        """{threshold key: (lost + contacts that slipped more than it) / contacts before}.

        Lost contacts count at every threshold, as in :attr:`yield_fraction`. Empty when the
        slip lengths are unknown.
        """
        if self.slip_m is None or self.n_before == 0:
            return {}
        slip = np.where(np.isfinite(self.slip_m), self.slip_m, -np.inf)
        lost = int(self.lost.sum())
        return {threshold_key(t): float(lost + np.sum(slip > t)) / self.n_before
                for t in thresholds}

    def summary(self) -> dict[str, Any]:
        """Counts, fractions and fit diagnostics as plain values (for JSON and HDF5 attrs)."""
        return {
            "n_before": self.n_before, "n_after": self.n_after,
            "lost": int(self.lost.sum()), "created": int(self.created.sum()),
            "slid": int(self.slid_before.sum()),
            "slid_pairs": int(self.slid_before[:self.n_pairs_before].sum()),
            "slid_walls": int(self.slid_before[self.n_pairs_before:].sum()),
            "yield_fraction": self.yield_fraction,
            "created_fraction": self.created_fraction,
            "sliding_fraction_by_slip_m": self.fraction_by_slip_m(),
            "slip_tolerance": self.tolerance,
            "n_uncertain": self.n_uncertain,
            "max_rotation_rad": self.max_rotation,
            "max_slip_kept": float(np.nanmax(np.where(self.slid_before | self.lost, np.nan,
                                                      self.slip), initial=0.0)),
        }


def detect_yields(before: ContactState, after: ContactState, material: Material,
                  tolerance: float = SLIP_TOLERANCE, iterations: int = 12) -> YieldEvents:
    """Classify the contacts of two rest states into lost, created, slid and kept.

    The steps: match the contacts of the two states by key, write the kinematic equation of
    each common contact, fit the bead rotations, and call slid the contacts whose spring
    change the fitted motion leaves unexplained by more than ``tolerance`` (module
    docstring).

    Parameters
    ----------
    before, after
        The rest states before and after the tap.
    material
        Bead material (for k_t and mu).
    tolerance
        Slip threshold in units of the spring length at the Coulomb limit.
    iterations
        Most rounds of the rotation fit; each down-weights the contacts that the previous
        one found sliding (iteratively reweighted least squares, Cauchy weights).
    """
    if not tolerance > 0:
        raise InputError("tolerance", tolerance, "> 0")
    mt = slip_fit.match_contacts(before, after)
    eq = slip_fit.contact_equations(before, after, material, mt)
    if eq.n:
        a = slip_fit.rotation_matrix(eq, len(before.particle_id))
        slip, theta, done = slip_fit.fit_slips(eq, a, tolerance, iterations)
        uncertain, max_rotation = slip_fit.uncertain_contacts(eq, theta, before.radius, tolerance)
    else:
        slip, done = np.zeros(0), 0
        uncertain, max_rotation = np.zeros(0, bool), 0.0
    return _assemble(before, after, mt, slip, eq.scale, tolerance, done, uncertain,
                     max_rotation)


def _assemble(before: ContactState, after: ContactState, mt: slip_fit.Matched, slip: np.ndarray,
              scale: np.ndarray, tolerance: float, done: int, uncertain: np.ndarray,
              max_rotation: float) -> YieldEvents:
    """The per-state masks of the events from the slips of the common contacts."""
    slid_flag = slip >= tolerance
    with np.errstate(invalid="ignore"):
        metres = slip * scale  # back to a length: the unexplained spring change
    npb, npa = len(mt.lost_p), len(mt.created_p)
    m_p = len(mt.ib)
    nb_tot, na_tot = npb + before.n_walls, npa + after.n_walls
    slid_before = np.zeros(nb_tot, bool)
    slid_after = np.zeros(na_tot, bool)
    slip_before = np.full(nb_tot, np.nan)
    slip_m = np.full(nb_tot, np.nan)
    slid_before[mt.ib] = slid_flag[:m_p]
    slid_after[mt.ia] = slid_flag[:m_p]
    slip_before[mt.ib] = slip[:m_p]
    slip_m[mt.ib] = metres[:m_p]
    if mt.wb is not None and len(mt.wb):
        slid_before[npb + mt.wb] = slid_flag[m_p:]
        slid_after[npa + mt.wa] = slid_flag[m_p:]
        slip_before[npb + mt.wb] = slip[m_p:]
        slip_m[npb + mt.wb] = metres[m_p:]
    return YieldEvents(
        n_before=nb_tot, n_after=na_tot, n_pairs_before=npb, n_pairs_after=npa,
        lost=np.concatenate([mt.lost_p, mt.lost_w]),
        created=np.concatenate([mt.created_p, mt.created_w]),
        slid_before=slid_before, slid=slid_after, slip=slip_before, tolerance=tolerance,
        n_fit_iterations=done, n_uncertain=int(uncertain.sum()), max_rotation=max_rotation,
        slip_m=slip_m)


