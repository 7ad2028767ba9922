"""Aging of the synthetic speckle: ``g(t_w, t)`` and ``tau(t_w)`` from the kept rest states.

``t_w`` counts the gentle (probing) taps applied before a rest state, as in the paper; the
state kept just before the first gentle tap has ``t_w = 0``. For every pair of kept states
``t_w < t_w + t`` of the probing stage, the particles of the probe slab at ``t_w`` are
followed to ``t_w + t`` (matched by id), the rigid and affine motion is removed and the
slab formula gives ``g`` (:mod:`taplab.analysis.dws`). A stretched exponential is then
fitted per ``t_w`` and a power law to ``tau(t_w)`` (:mod:`taplab.analysis.fits`).

The rest states and the tap table come from a run (``taplab.analysis.pipeline.fit`` reads
them); this module works on arrays.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from taplab.analysis import dws, fits
from taplab.workflow.errors import DataError, InputError

#: Fewest lags per ``t_w`` for a two-parameter stretched-exponential fit with one dof.
MIN_LAGS = 3
#: Fewest ``t_w`` with a fitted ``tau`` for a power law with one dof.
MIN_TW = 3
#: Fewest kept rest states that can give MIN_TW fits of MIN_LAGS lags each: the i-th state
#: from the end has i later partners, so the earliest MIN_TW states need MIN_LAGS + MIN_TW - 1
#: later ones.
MIN_STATES = MIN_LAGS + MIN_TW


@dataclass(frozen=True)
class RestState:
    """Particles of one kept rest state (sorted by id)."""

    tap: int
    stage: str
    ids: NDArray[np.int64]
    positions: NDArray[np.float64]
    radii: NDArray[np.float64]
    box: NDArray[np.float64] | None = None


def waiting_times(states: Sequence[RestState], taps: dict[str, NDArray], stage: str | None
                  ) -> tuple[str, list[tuple[int, RestState]]]:
    """Give each rest state of the probing stage its ``t_w``.

    Parameters
    ----------
    states
        Kept rest states, sorted by tap.
    taps
        The per-tap table (columns ``index`` and ``stage``), empty if unknown.
    stage
        Name of the probing (gentle) stage
        (:meth:`taplab.workflow.rundata.RunData.probing_stage`); ``None`` when the run has
        none, which is refused.

    Returns
    -------
    stage, [(t_w, state)]
        The state kept just before the first tap of the stage gets ``t_w = 0``.
    """
    if not states:
        raise InputError("run.states", 0, f">= {MIN_STATES} kept rest states")
    if stage is None:
        raise InputError("fit.stage", None, "a probing stage: taps of amplitude > 0 with kept "
                         "rest states")
    if "stage" in taps and "index" in taps and len(taps["index"]):
        idx = np.asarray(taps["index"], dtype=np.int64)
        in_stage = np.sort(idx[np.asarray(taps["stage"]) == stage])
        if in_stage.size == 0:
            known = sorted(set(map(str, taps["stage"])))
            raise InputError("fit.stage", stage, f"one of {', '.join(known)}")
        first = int(in_stage[0])
        out = []
        for s in states:
            if s.tap < first - 1 or s.tap > in_stage[-1]:
                continue
            out.append((int(np.searchsorted(in_stage, s.tap, side="right")), s))
        return stage, out
    # Without a tap table the states' own stage labels must do; the first state of the stage
    # is then taken as t_w = 0 and taps are assumed consecutive.
    chosen = [s for s in states if s.stage == stage]
    if not chosen:
        raise InputError("fit.stage", stage, f"one of {sorted({s.stage for s in states})}")
    t0 = chosen[0].tap
    return stage, [(s.tap - t0, s) for s in chosen]


@dataclass
class AgingResult:
    """Long-form table of ``g(t_w, t)`` and the fits made from it.

    Attributes
    ----------
    tw, lag
        Waiting time and lag of every pair [taps].
    g, g_err
        Synthetic speckle correlation and its sampling error.
    X, msd, n_particles
        ``k0^2 <dr^2>``, the relative mean-square displacement [m^2] and the probe size.
    per_tw
        ``{t_w: FitResult}`` of the stretched exponentials that could be fitted.
    power_law
        ``tau = A t_w^beta`` over the successful per-``t_w`` fits with ``t_w > 0``.
    alpha
        Weighted mean of ``alpha`` over those fits (:func:`taplab.analysis.fits.weighted_mean`).
    X_err
        Standard error of ``X`` over the probe's beads (``None`` when not kept), for
        :func:`pool`.
    """

    stage: str
    optics: dws.Optics
    probe: dws.ProbeVolume
    method: str
    tw: NDArray[np.int64]
    lag: NDArray[np.int64]
    g: NDArray[np.float64]
    g_err: NDArray[np.float64]
    X: NDArray[np.float64]
    msd: NDArray[np.float64]
    n_particles: NDArray[np.int64]
    period_x: float | None
    n_states: int = 0
    displacement_scale: float = 1.0
    per_tw: dict[int, fits.FitResult] = field(default_factory=dict)
    power_law: fits.FitResult | None = None
    alpha: dict | None = None
    messages: list[str] = field(default_factory=list)
    X_err: NDArray[np.float64] | None = None

    def curve(self, tw: int) -> tuple[NDArray, NDArray, NDArray]:
        """``(t, g, g_err)`` at one waiting time, sorted by lag."""
        m = self.tw == tw
        o = np.argsort(self.lag[m])
        return self.lag[m][o], self.g[m][o], self.g_err[m][o]

    def tau_table(self) -> dict[str, list]:
        """Successful per-``t_w`` fits as JSON-ready columns."""
        rows = [(tw, r) for tw, r in sorted(self.per_tw.items()) if r.success]
        return {
            "t_w": [tw for tw, _ in rows],
            "tau": [r["tau"] for _, r in rows],
            "tau_err": [r.error("tau") for _, r in rows],
            "tau_ci95": [list(r.ci["tau"]) for _, r in rows],
            "alpha": [r["alpha"] for _, r in rows],
            "alpha_err": [r.error("alpha") for _, r in rows],
            "reduced_chi2": [r.reduced_chi2 for _, r in rows],
            "n_lags": [r.n for _, r in rows],
            # a tau beyond the longest lag is the fit's extrapolation, not a measured decay
            "max_lag": [int(self.lag[self.tw == tw].max()) for tw, _ in rows],
        }


def correlations(pairs: Sequence[tuple[int, RestState]], optics: dws.Optics,
                 probe: dws.ProbeVolume, period_x: float | None, method: str = dws.GAUSSIAN,
                 periodic: tuple[bool, bool] = (True, False),
                 displacement_scale: float = 1.0) -> dict[str, NDArray]:
    """``g`` for every pair of states ``(t_w, t_w + t)`` of the probing stage."""
    rows: dict[str, list] = {k: [] for k in ("tw", "lag", "g", "g_err", "X", "msd", "n",
                                             "X_err")}
    for i, (tw0, s0) in enumerate(pairs):
        r0 = s0.radii
        if not np.all(np.isfinite(r0)):
            raise DataError(f"rest state after tap {s0.tap}: particles/radius missing")
        sel = probe.select(s0.positions, r0, periodic=periodic)
        ids = s0.ids[sel]
        x0 = s0.positions[sel]
        for tw1, s1 in pairs[i + 1:]:
            if tw1 <= tw0:
                continue
            common, i0, i1 = np.intersect1d(ids, s1.ids, assume_unique=True,
                                            return_indices=True)
            if common.size < 10:
                raise DataError(f"rest states after taps {s0.tap} and {s1.tap}: only "
                                f"{common.size} probe particles in common")
            res = dws.msdws(x0[i0], s1.positions[i1], optics, period=period_x, method=method,
                            displacement_scale=displacement_scale)
            for k, v in zip(rows, (tw0, tw1 - tw0, res.g, res.g_err, res.X, res.msd,
                                   common.size, res.X_err), strict=True):
                rows[k].append(v)
    return {k: np.asarray(v) for k, v in rows.items()}


def require_states(pairs: Sequence[tuple[int, RestState]], stage: str) -> None:
    """Refuse a probing stage with fewer than :data:`MIN_STATES` kept rest states."""
    if len(pairs) < MIN_STATES:
        raise InputError(
            "run.kept_rest_states", len(pairs),
            f">= {MIN_STATES} in the probing stage {stage!r} (a stretched exponential needs "
            f"{MIN_LAGS} lags per t_w and the power law {MIN_TW} values of t_w); rerun with "
            f"more kept states")


def lateral_period(pairs: Sequence[tuple[int, RestState]], given: float | None,
                   recorded: float | None) -> float | None:
    """The box length along x [m]: ``given``, else the first state's box, else ``recorded``.

    ``None`` means x is not periodic (or its period is unknown): no unwrapping.
    """
    if given is not None:
        return given
    box = pairs[0][1].box if pairs else None
    if box is not None:
        return float(box[0, 1] - box[0, 0])
    return recorded


def analyse(pairs: Sequence[tuple[int, RestState]], stage: str,
            optics: dws.Optics | None = None, probe: dws.ProbeVolume | None = None,
            period_x: float | None = None, periodic_y: bool = False,
            method: str = dws.GAUSSIAN, displacement_scale: float = 1.0) -> AgingResult:
    """Synthetic MSDWS of the probing stage: ``g(t_w, t)``, ``tau(t_w)``, ``alpha``, ``beta``.

    Parameters
    ----------
    pairs
        ``[(t_w, state)]`` of the probing stage (:func:`waiting_times`).
    stage
        Its name.
    optics, probe
        DWS parameters and probe slab (defaults of :mod:`taplab.analysis.dws`).
    period_x
        Lateral box length [m] (:func:`lateral_period`); ``None``: x is taken as walled.
    periodic_y
        Whether y is periodic too (a fully periodic window has no side walls).
    method
        ``"gaussian"`` or ``"sinc"``, see :func:`taplab.analysis.dws.decorrelation_variable`.
    displacement_scale
        Factor (> 0) on the relative displacements
        (:func:`taplab.analysis.dws.msdws`).

    Raises
    ------
    InputError
        With fewer than :data:`MIN_STATES` kept rest states in the probing stage.
    """
    optics = optics or dws.Optics()
    probe = probe or dws.ProbeVolume()
    require_states(pairs, stage)
    messages = []
    periodic_x = period_x is not None
    if not periodic_x:
        messages.append("no lateral box length found: x treated as walled (no unwrapping)")
    displacement_scale = float(displacement_scale)
    rows = correlations(pairs, optics, probe, period_x if periodic_x else None, method,
                        periodic=(periodic_x, periodic_y), displacement_scale=displacement_scale)
    res = AgingResult(stage, optics, probe, method, rows["tw"].astype(np.int64),
                      rows["lag"].astype(np.int64), rows["g"], rows["g_err"], rows["X"],
                      rows["msd"], rows["n"].astype(np.int64), period_x if periodic_x else None,
                      n_states=len(pairs), displacement_scale=displacement_scale,
                      messages=messages, X_err=rows["X_err"])
    fit_aging(res)
    return res


def pool(results: Sequence[AgingResult]) -> AgingResult:
    """One probe over independent packs: their displacements pooled at each ``(t_w, t)``.

    The paper's probe averages over a volume far larger than one simulated window. A probe
    made of several independent windows sees, at each pair of states, the union of their
    beads: ``X`` is then the bead-weighted mean of the windows' ``X`` (``"gaussian"``: ``X``
    is a mean over beads; ``"sinc"``: the mean is over ``exp(-X / 3)``), each window's
    relative displacements taken about its own affine motion, as one window's are. Only the
    pairs every pack has are pooled; the stretched exponentials and power laws are then
    fitted as for one pack (:func:`fit_aging`).

    Parameters
    ----------
    results
        The packs' analyses, with the same optics and method (their probes may differ).

    Raises
    ------
    InputError
        Fewer than two packs, different optics or methods, or no pair of states in common.
    """
    if len(results) < 2:
        raise InputError("pool.packs", len(results), ">= 2 analysed packs")
    first = results[0]
    for r in results[1:]:
        if r.method != first.method or r.optics != first.optics:
            raise InputError("pool.method", r.method,
                             f"the first pack's method and optics ({first.method})")
    keys = [set(zip(r.tw.tolist(), r.lag.tolist(), strict=True)) for r in results]
    common = sorted(set.intersection(*keys))
    if not common:
        raise InputError("pool.pairs", 0, ">= 1 (t_w, t) pair of states in every pack")
    tw = np.array([k[0] for k in common], dtype=np.int64)
    lag = np.array([k[1] for k in common], dtype=np.int64)
    n = np.zeros(len(common))
    acc = np.zeros(len(common))  # sum over packs of n * (X, or exp(-X/3) for sinc)
    var = np.zeros(len(common))  # sum of (n * its standard error)^2
    msd = np.zeros(len(common))
    for r in results:
        where = {k: i for i, k in enumerate(zip(r.tw.tolist(), r.lag.tolist(), strict=True))}
        idx = np.array([where[k] for k in common])
        ni = r.n_particles[idx].astype(float)
        X = r.X[idx]
        if r.X_err is None:
            raise InputError("pool.X_err", None, "packs analysed by analyse() (X_err kept)")
        X_err = r.X_err[idx]
        if first.method == dws.SINC:
            m = np.exp(-X / 3.0)
            acc += ni * m
            var += (ni * m * X_err / 3.0) ** 2
        else:
            acc += ni * X
            var += (ni * X_err) ** 2
        msd += ni * r.msd[idx]
        n += ni
    if first.method == dws.SINC:
        m = acc / n
        X = -3.0 * np.log(m)
        X_err = 3.0 * np.sqrt(var) / n / m
    else:
        X = acc / n
        X_err = np.sqrt(var) / n
    g, g_err = dws.correlation_and_error(X, X_err, first.optics)
    res = AgingResult(first.stage, first.optics, first.probe, first.method, tw, lag,
                      np.asarray(g, dtype=float), np.asarray(g_err, dtype=float), X, msd / n,
                      n.astype(np.int64), first.period_x,
                      n_states=min(r.n_states for r in results),
                      displacement_scale=first.displacement_scale,
                      messages=[f"probe pooled over {len(results)} packs"])
    return fit_aging(res)


def interpolate_tau(t_w: ArrayLike, tau: ArrayLike, at: float) -> float | None:
    """``tau`` at ``at`` by log-log interpolation of the measured ``tau(t_w)``; ``None``
    outside the measured ``t_w > 0`` (no extrapolation)."""
    t = np.asarray(t_w, float)
    y = np.asarray(tau, float)
    ok = (t > 0) & np.isfinite(y) & (y > 0)
    t, y = t[ok], y[ok]
    if t.size == 0 or not t.min() <= at <= t.max():
        return None
    o = np.argsort(t)
    return float(np.exp(np.interp(np.log(at), np.log(t[o]), np.log(y[o]))))


def power_law_by_decade(tw: ArrayLike, tau: ArrayLike, tau_err: ArrayLike
                        ) -> list[tuple[int, int, fits.FitResult | None]]:
    """``tau = A t_w^beta`` fitted within each decade of ``t_w`` apart.

    One power law over every ``t_w`` hides a change of slope: a pack whose ``tau`` grows over
    the first ten taps and then levels off (seen on the densest reference-window packs) gets
    one small ``beta`` with a large reduced chi-square. Fitted per decade, the growth and the
    plateau are told apart.

    Parameters
    ----------
    tw, tau, tau_err
        Waiting times (taps, > 0), the fitted ``tau`` and its standard error.

    Returns
    -------
    list of (low, high, FitResult or None)
        One entry per decade ``[low, high)`` (1-10, 10-100, ...) holding a ``t_w``; ``None``
        when it holds fewer than :data:`MIN_TW` of them (or they do not constrain the fit).
    """
    tw = np.asarray(tw, dtype=float)
    tau = np.asarray(tau, dtype=float)
    err = np.asarray(tau_err, dtype=float)
    keep = tw > 0
    out: list[tuple[int, int, fits.FitResult | None]] = []
    if not keep.any():
        return out
    for k in range(int(np.floor(np.log10(tw[keep].min()))),
                   int(np.floor(np.log10(tw[keep].max()))) + 1):
        low, high = 10**k, 10 ** (k + 1)
        inside = keep & (tw >= low) & (tw < high)
        fit = None
        if np.count_nonzero(inside) >= MIN_TW:
            try:
                fit = fits.fit_power_law(tw[inside], tau[inside], err[inside])
            except InputError:  # too few usable points once the invalid ones are dropped
                fit = None
        out.append((low, high, fit))
    return out


def power_law_within_lags(tw: ArrayLike, tau: ArrayLike, tau_err: ArrayLike,
                          max_lag: ArrayLike) -> tuple[fits.FitResult | None, list[int]]:
    """``tau = A t_w^beta`` over the ``t_w`` whose ``tau`` lies within their longest lag.

    A per-``t_w`` fit is kept up to ``tau`` = :data:`taplab.analysis.fits.MAX_EXTRAPOLATION`
    times the longest lag; between one and that many lags the decay to ``1/e`` is the
    stretched exponential's extrapolation, not a measured decay. Such ``tau`` come late in a
    run, at the longest ``t_w``, and carry the power law's end: this fit without them says
    whether ``beta`` rests on them.

    Parameters
    ----------
    tw, tau, tau_err
        Waiting times (taps), the fitted ``tau`` and its standard error.
    max_lag
        The longest lag measured at each ``t_w`` (taps).

    Returns
    -------
    fit, left_out
        The power law over the ``t_w > 0`` with ``tau <= max_lag`` (``None`` with fewer than
        :data:`MIN_TW` of them), and the ``t_w`` left out for a ``tau`` beyond their lags.
    """
    tw = np.asarray(tw, dtype=float)
    tau = np.asarray(tau, dtype=float)
    err = np.asarray(tau_err, dtype=float)
    lag = np.asarray(max_lag, dtype=float)
    beyond = tau > lag
    left_out = [int(t) for t in tw[beyond]]
    keep = (tw > 0) & ~beyond
    if np.count_nonzero(keep) < MIN_TW:
        return None, left_out
    try:
        return fits.fit_power_law(tw[keep], tau[keep], err[keep]), left_out
    except InputError:  # too few usable points once the invalid ones are dropped
        return None, left_out


def fit_aging(res: AgingResult) -> AgingResult:
    """Fill ``per_tw``, ``alpha`` and ``power_law`` of ``res`` from its ``g`` table."""
    for tw in np.unique(res.tw):
        t, g, e = res.curve(int(tw))
        if len(t) < MIN_LAGS:
            continue
        res.per_tw[int(tw)] = fits.fit_stretched_exponential(t, g, e)
    ok = [(tw, r) for tw, r in sorted(res.per_tw.items()) if r.success]
    if ok:
        res.alpha = fits.weighted_mean([r["alpha"] for _, r in ok],
                                       [r.error("alpha") for _, r in ok])
    pos = [(tw, r) for tw, r in ok if tw > 0]
    if len(pos) >= MIN_TW:
        res.power_law = fits.fit_power_law([tw for tw, _ in pos], [r["tau"] for _, r in pos],
                                           [r.error("tau") for _, r in pos])
    else:
        res.messages.append(
            f"only {len(pos)} t_w > 0 with a decaying g fitted; the power law needs {MIN_TW}")
    return res
