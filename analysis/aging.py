"""Aging of the synthetic speckle: ``g(t_w, t)`` and ``tau(t_w)`` from the kept rest states.

``t_w`` counts the gentle (probing) taps applied before a rest state, as in the paper; the
state kept just before the first gentle tap has ``t_w = 0``. For every pair of kept states
``t_w < t_w + t`` of the probing stage, the particles of the probe slab at ``t_w`` are
followed to ``t_w + t`` (matched by id), the rigid and affine motion is removed and the
slab formula gives ``g`` (:mod:`taplab.analysis.dws`). A stretched exponential is then
fitted per ``t_w`` and a power law to ``tau(t_w)`` (:mod:`taplab.analysis.fits`).

Run files follow :mod:`taplab.workflow.layout`. The lateral period of the box is read from a
``box`` attribute ((3, 2) bounds) of the state, its ``particles`` group or the file root, or
from ``params_json``; it can be given explicitly.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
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


def _str(v: object) -> str:
    return v.decode() if isinstance(v, bytes) else str(v)


def read_taps(h5) -> dict[str, NDArray]:
    """The per-tap table ``/taps`` as a dict of columns (group of datasets or a compound one)."""
    if "taps" not in h5:
        return {}
    node = h5["taps"]
    if hasattr(node, "keys"):
        out = {}
        for k in node:
            a = node[k][()]
            if a.dtype.kind in "OS":
                a = np.array([_str(v) for v in a])
            out[k] = a
        return out
    arr = node[()]
    out = {}
    for k in arr.dtype.names or ():
        a = arr[k]
        out[k] = np.array([_str(v) for v in a]) if a.dtype.kind in "OS" else a
    return out


def _box_from(attrs) -> NDArray | None:
    if "box" in attrs:
        b = np.asarray(attrs["box"], dtype=float)
        if b.shape == (3, 2):
            return b
        if b.shape == (2, 3):
            return b.T
    if "box_lo" in attrs and "box_hi" in attrs:
        return np.stack([np.asarray(attrs["box_lo"], float), np.asarray(attrs["box_hi"], float)],
                        axis=1)
    return None


def _find(params: dict, key: str):
    """First value stored under ``key`` anywhere in nested run parameters."""
    stack = [params]
    while stack:
        d = stack.pop()
        if not isinstance(d, dict):
            continue
        if key in d:
            return d[key]
        stack.extend(v for v in d.values() if isinstance(v, dict))
    return None


def lateral_geometry(params: dict) -> tuple[float | None, bool | None]:
    """``(period_x, periodic_y)`` from the run parameters, ``None`` where not recorded.

    The scene records its window (``cell.window_x_m``) and which walls exist
    (``cell.walls``): a lateral direction without walls is periodic.
    """
    walls = _find(params, "walls")
    lx = _find(params, "window_x_m")
    px = None
    if isinstance(lx, (int, float)) and lx > 0:
        if walls is None or not any(str(w).startswith("x") for w in walls):
            px = float(lx)
    py = None if walls is None else not any(str(w).startswith("y") for w in walls)
    return px, py


def read_states(path: str | Path) -> tuple[list[RestState], dict[str, NDArray], dict]:
    """Read every kept rest state, the tap table and the run parameters of ``run.h5``.

    Raises
    ------
    DataError
        When the file is not readable or a state lacks ``particles/id`` or ``position``.
    """
    import h5py

    path = Path(path)
    try:
        h5 = h5py.File(path, "r")
    except OSError as exc:
        raise DataError(f"{path}: cannot open as HDF5 ({exc})") from None
    states = []
    with h5:
        params = {}
        if "params_json" in h5.attrs:
            try:
                params = json.loads(_str(h5.attrs["params_json"]))
            except json.JSONDecodeError:
                params = {}
        root_box = _box_from(h5.attrs)
        taps = read_taps(h5)
        for key in sorted(h5.get("states", {})):
            where = f"{path}: snapshot /states/{key}"
            try:
                grp = h5["states"][key]
            except (KeyError, OSError) as exc:
                # States may be external links into the stage folders; a moved or partial
                # copy of the run breaks them.
                link = h5["states"].get(key, getlink=True)
                target = getattr(link, "filename", "?")
                raise DataError(f"{where}: cannot open ({exc}); it links to {target}, "
                                "relative to the run directory") from None
            if "particles" not in grp:
                raise DataError(f"{where}: no particles group")
            pg = grp["particles"]
            for need in ("id", "position"):
                if need not in pg:
                    raise DataError(f"{where}: particles/{need} missing")
            ids = np.asarray(pg["id"][()], dtype=np.int64)
            pos = np.asarray(pg["position"][()], dtype=float)
            if pos.shape != (len(ids), 3):
                raise DataError(f"{where}: position shape {pos.shape} for {len(ids)} ids")
            rad = (np.asarray(pg["radius"][()], dtype=float) if "radius" in pg
                   else np.full(len(ids), np.nan))
            order = np.argsort(ids, kind="stable")
            box = _box_from(grp.attrs)
            if box is None:
                box = _box_from(pg.attrs)
            if box is None:
                box = root_box
            tap = int(grp.attrs.get("tap", int(key)))
            states.append(RestState(tap, _str(grp.attrs.get("stage", "")), ids[order],
                                    pos[order], rad[order], box))
    states.sort(key=lambda s: s.tap)
    return states, taps, params


def _probing_stage(states: Sequence[RestState], taps: dict[str, NDArray]) -> str:
    """The stage of gentle taps: the weakest amplitude among stages with kept states.

    A protocol may end with a reset (strong taps) after the probing stage, so "the last
    stage" is not it. Ties go to the stage with more kept states; without amplitudes in the
    tap table, the stage with the most kept states.
    """
    if "stage" in taps and "index" in taps and len(taps["stage"]):
        idx = np.asarray(taps["index"], dtype=np.int64)
        names = np.asarray(taps["stage"]).astype(str)
        stage_of = dict(zip(idx.tolist(), names.tolist(), strict=True))
        kept: dict[str, int] = {}
        for s in states:
            name = stage_of.get(s.tap)
            if name is not None:
                kept[name] = kept.get(name, 0) + 1
        if kept:
            amp = {}
            if "amplitude_m" in taps:
                a = np.asarray(taps["amplitude_m"], dtype=float)
                for name in kept:
                    vals = a[names == name]
                    vals = vals[np.isfinite(vals)]
                    amp[name] = float(vals.min()) if vals.size else np.inf
            return min(kept, key=lambda n: (amp.get(n, 0.0), -kept[n]))
    counts: dict[str, int] = {}
    for s in states:
        counts[s.stage] = counts.get(s.stage, 0) + 1
    return max(counts, key=lambda n: counts[n])


def waiting_times(states: Sequence[RestState], taps: dict[str, NDArray], stage: str | None
                  ) -> tuple[str, list[tuple[int, RestState]]]:
    """Pick the probing stage and give each of its rest states its ``t_w``.

    Parameters
    ----------
    stage
        Name of the probing (gentle) stage; default: the stage of the last kept state.

    Returns
    -------
    stage, [(t_w, state)]
        The state kept just before the first tap of the stage gets ``t_w = 0``.
    """
    if not states:
        raise InputError("run.states", 0, f">= {MIN_STATES} kept rest states")
    if stage is None:
        stage = _probing_stage(states, taps)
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
    rows: dict[str, list] = {k: [] for k in ("tw", "lag", "g", "g_err", "X", "msd", "n")}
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
                                   common.size), strict=True):
                rows[k].append(v)
    return {k: np.asarray(v) for k, v in rows.items()}


def analyse(path: str | Path, optics: dws.Optics | None = None,
            probe: dws.ProbeVolume | None = None, stage: str | None = None,
            period_x: float | None = None, method: str = dws.GAUSSIAN,
            periodic_y: bool | None = None, displacement_scale: float | str = 1.0
            ) -> AgingResult:
    """Synthetic MSDWS of a run: ``g(t_w, t)``, ``tau(t_w)``, ``alpha`` and ``beta``.

    Parameters
    ----------
    path
        ``run.h5`` of a run.
    optics, probe
        DWS parameters and probe slab (defaults of :mod:`taplab.analysis.dws`).
    stage
        The probing stage; default the stage of the last kept state.
    period_x
        Lateral box length [m]; default from the file, else x is taken as non-periodic.
    method
        ``"gaussian"`` or ``"sinc"``, see :func:`taplab.analysis.dws.decorrelation_variable`.
    displacement_scale
        Factor on the relative displacements, or ``"hertz"`` for
        :func:`taplab.analysis.dws.hertz_displacement_scale` of the run's softened and real
        Young's moduli (``scene.beads.youngs_modulus_pa`` and ``youngs_modulus_real_pa``).
    periodic_y
        Whether y is periodic too (a fully periodic window has no side walls); default from
        the run parameters, else walled as in the cell.

    Raises
    ------
    InputError
        With fewer than :data:`MIN_STATES` kept rest states in the probing stage.
    """
    optics = optics or dws.Optics()
    probe = probe or dws.ProbeVolume()
    states, taps, params = read_states(path)
    stage, pairs = waiting_times(states, taps, stage)
    if len(pairs) < MIN_STATES:
        raise InputError(
            "run.kept_rest_states", len(pairs),
            f">= {MIN_STATES} in the probing stage {stage!r} (a stretched exponential needs "
            f"{MIN_LAGS} lags per t_w and the power law {MIN_TW} values of t_w); rerun with "
            f"more kept states")
    messages = []
    periodic_x = True
    px_params, py_params = lateral_geometry(params)
    if periodic_y is None:
        periodic_y = bool(py_params) if py_params is not None else False
    if period_x is None:
        box = pairs[0][1].box
        if box is not None:
            period_x = float(box[0, 1] - box[0, 0])
        else:
            period_x = px_params
        if period_x is None:
            periodic_x = False
            messages.append("no lateral box length found: x treated as walled (no unwrapping)")
    if displacement_scale == "hertz":
        e, e_real = _find(params, "youngs_modulus_pa"), _find(params, "youngs_modulus_real_pa")
        if not (isinstance(e, (int, float)) and isinstance(e_real, (int, float))):
            raise InputError("fit.displacement_scale", "hertz", "a run whose parameters record "
                             "youngs_modulus_pa and youngs_modulus_real_pa, or a number")
        displacement_scale = dws.hertz_displacement_scale(e, e_real)
    displacement_scale = float(displacement_scale)
    rows = correlations(pairs, optics, probe, period_x if periodic_x else None, method,
                        periodic=(periodic_x, periodic_y), displacement_scale=displacement_scale)
    res = AgingResult(stage, optics, probe, method, rows["tw"].astype(np.int64),
                      rows["lag"].astype(np.int64), rows["g"], rows["g_err"], rows["X"],
                      rows["msd"], rows["n"].astype(np.int64), period_x if periodic_x else None,
                      n_states=len(pairs), displacement_scale=displacement_scale,
                      messages=messages)
    fit_aging(res)
    return res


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
