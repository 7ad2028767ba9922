"""Fitting one run: synthetic MSDWS, aging exponents, compaction laws and the trap model.

:func:`fit_run` reads a run directory (through :class:`~taplab.workflow.rundata.RunData`),
writes ``RUN/fit.json``, the group ``/fit`` of ``run.h5`` and the figures
``RUN/figures/fit_*.png``, and returns what it wrote to ``fit.json``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import aging, dws
from taplab.analysis.compaction import fit_compaction, phi_column, phi_s, phi_s_gauges
from taplab.analysis.controls import pack_controls
from taplab.analysis.figures import fit as fit_figures
from taplab.analysis.pipeline import fit_trap, readers
from taplab.analysis.pipeline.numtext import interval
from taplab.workflow import store
from taplab.workflow.errors import ConfigError, DataError, InputError, TaplabError
from taplab.workflow.layout import FIT
from taplab.workflow.rundata import RunData
from taplab.workflow.rundir import holder

#: The fit of a run (or of a sweep), in the run directory.
FIT_JSON = FIT


@dataclass
class FitOptions:
    """What ``taplab fit`` does; the fields mirror its command-line options.

    ``displacement_scale`` is a factor > 0 (or its text); ``compare`` names other run
    directories drawn in the figures (their ``fit.json`` must exist).
    """

    stage: str | None = None
    wavelength: float = dws.HENE_WAVELENGTH
    refractive_index: float = dws.WATER_INDEX
    L_over_lstar: float = dws.DEFAULT_L_OVER_LSTAR
    probe_height: float = 1 / 3
    probe_thickness: float = 6.0
    wall_margin: float = 2.0
    period_x: float | None = None
    periodic_y: bool | None = None
    method: str = dws.GAUSSIAN
    displacement_scale: float | str = 1.0
    clock: str = "taps"
    fit_time_scale: bool = False
    compare: Sequence[Path] = ()
    figures: bool = True

    def optics(self) -> dws.Optics:
        return dws.Optics(wavelength=self.wavelength, refractive_index=self.refractive_index,
                          L_over_lstar=self.L_over_lstar)

    def probe(self) -> dws.ProbeVolume:
        return dws.ProbeVolume(relative_height=self.probe_height,
                               thickness_d=self.probe_thickness, wall_margin_d=self.wall_margin)

    def scale(self) -> float:
        """The displacement scale as a number > 0.

        Raises
        ------
        InputError
            For anything else, ``"hertz"`` included: the rescaling by (E/E_real)^(2/3) it
            used to select was dropped (the displacements do not follow Hertz's law).
        """
        scale = self.displacement_scale
        if isinstance(scale, str) and scale.strip().lower() == "hertz":
            raise InputError("--displacement-scale", scale, "a number > 0 ('hertz' is no "
                             "longer accepted: the measured displacement per gentle tap grows "
                             "with E instead of following Hertz's E^(-2/3); see "
                             "docs/aging-analysis.md)")
        try:
            value = float(scale)
        except (TypeError, ValueError):
            raise InputError("--displacement-scale", scale, "a number > 0") from None
        if not (np.isfinite(value) and value > 0):
            raise InputError("--displacement-scale", scale, "a number > 0")
        return value


def analyse_aging(run: RunData | str | Path, optics: dws.Optics | None = None,
                  probe: dws.ProbeVolume | None = None, stage: str | None = None,
                  period_x: float | None = None, method: str = dws.GAUSSIAN,
                  periodic_y: bool | None = None, displacement_scale: float = 1.0
                  ) -> aging.AgingResult:
    """Synthetic MSDWS of a run's probing stage (:func:`taplab.analysis.aging.analyse`).

    Parameters
    ----------
    run
        The run (or its directory).
    stage
        The probing stage; default :meth:`~taplab.workflow.rundata.RunData.probing_stage`.
    period_x
        Lateral box length [m]; default a box recorded with the states, else the window of
        the run parameters when x is periodic.
    periodic_y
        Whether y is periodic; default from the run parameters.
    displacement_scale
        A factor on the relative displacements before they make the speckle correlation.
    """
    run = run if isinstance(run, RunData) else RunData(run)
    states = readers.rest_states(run)
    stage, pairs = aging.waiting_times(states, run.taps,
                                       stage if stage is not None else run.probing_stage())
    aging.require_states(pairs, stage)
    periodic_x, periodic_y_run = run.periodic()
    recorded = run.window_size()[0] if periodic_x else None
    return aging.analyse(pairs, stage, optics, probe,
                         aging.lateral_period(pairs, period_x, recorded),
                         periodic_y_run if periodic_y is None else bool(periodic_y),
                         method, float(displacement_scale))


def aging_block(res: aging.AgingResult) -> dict:
    """alpha, beta and tau(t_w) of one aging analysis, JSON-ready."""
    out: dict = {"alpha": res.alpha or {"value": None,
                                        "message": "no stretched exponential fitted"}}
    if res.power_law is not None:
        pl = res.power_law
        out["beta"] = {"value": pl["beta"], "err": pl.error("beta"), "ci95": list(pl.ci["beta"]),
                       "ln_A": pl["ln_A"], "reduced_chi2": pl.reduced_chi2, "n": pl.n}
    else:
        out["beta"] = {"value": None, "message": "; ".join(res.messages[-1:]) or
                       "power law not fitted"}
    out["tau"] = res.tau_table()
    # beta within each decade of t_w: growth and a plateau told apart (aging.power_law_by_decade)
    out["beta_by_decade"] = [
        {"t_w_range": [low, high], "value": None if f is None or not f.success else f["beta"],
         "ci95": None if f is None or not f.success else list(f.ci["beta"]),
         "n": 0 if f is None else f.n}
        for low, high, f in aging.power_law_by_decade(out["tau"]["t_w"], out["tau"]["tau"],
                                                      out["tau"]["tau_err"])]
    # beta without the tau that lie beyond their t_w's longest lag (extrapolated decays)
    within, left_out = aging.power_law_within_lags(
        out["tau"]["t_w"], out["tau"]["tau"], out["tau"]["tau_err"], out["tau"]["max_lag"])
    out["beta_within_lags"] = {
        "value": None if within is None or not within.success else within["beta"],
        "ci95": None if within is None or not within.success else list(within.ci["beta"]),
        "n": 0 if within is None else within.n, "t_w_left_out": left_out}
    out["tau"]["unsuccessful"] = {str(tw): r.message for tw, r in sorted(res.per_tw.items())
                                  if not r.success}
    return out


def fmt(v: float | None, digits: int = 3) -> str:
    """A number for the console and figure labels (``digits`` significant), ``n/a`` if None."""
    return "n/a" if v is None else f"{v:.{digits}g}"


def tau_curve(out: dict, label: str) -> dict:
    """One curve of the tau(t_w) figure from a fit.json block (its ``tau`` and ``beta``)."""
    beta = out.get("beta", {})
    return {"t_w": out["tau"]["t_w"], "tau": out["tau"]["tau"], "tau_err": out["tau"]["tau_err"],
            "label": label, "beta": beta.get("value"), "ln_A": beta.get("ln_A")}


def compaction_curve_of(root: Path, label: str) -> dict | None:
    """The compaction curve (with its fits) of another run, for a figure of several runs.

    The taps before that run's probing stage are fitted. ``None`` if the run has no readable
    ``run.h5`` or no phi column.
    """
    try:
        with RunData(root, rebuild=False) as other:
            taps, stage = other.taps, other.probing_stage()
    except TaplabError:
        return None
    return fit_compaction(taps, stage, label)[1]


def fit_run(root: str | Path, options: FitOptions | None = None) -> dict[str, Any]:
    """Fit one run directory; returns what was written to ``RUN/fit.json`` (JSON-ready).

    Raises
    ------
    ConfigError
        When another taplab process works on the run.
    InputError
        Without ``run.h5``, or with too few kept states in the probing stage.
    """
    return fit_and_analyse(root, options)[0]


def fit_and_analyse(root: str | Path, options: FitOptions | None = None
                    ) -> tuple[dict[str, Any], aging.AgingResult]:
    """:func:`fit_run`, also returning the aging analysis it fitted.

    A replica set pools its packs' analyses into one probe (:func:`aging.pool`); handing
    them on spares analysing every pack a second time.
    """
    opts = options or FitOptions()
    run = RunData(root)
    if not run.has_h5:
        raise InputError("RUN", str(root), "a run directory holding run.h5")
    pid = holder(run.layout)
    if pid is not None:
        raise ConfigError(f"another taplab process (pid {pid}) works on {root}; wait for it")
    optics, probe, scale = opts.optics(), opts.probe(), opts.scale()
    with run:
        res = analyse_aging(run, optics, probe, opts.stage, opts.period_x, opts.method,
                            opts.periodic_y, scale)
        messages = list(res.messages)
        taps = run.taps
        contacts, m = readers.dem_contacts(run, res.stage)
        messages += m
        try:
            initial = run.summary.get("initial")  # the prepared pack, for phi_s
        except DataError:
            initial = None  # phi_s is then read from the tap table alone
        out: dict = {
            "run": str(run.root), "stage": res.stage, "method": res.method,
            "optics": optics.as_dict(),
            "probe": {"relative_height": probe.relative_height,
                      "thickness_d": probe.thickness_d, "wall_margin_d": probe.wall_margin_d,
                      "n_particles_min": int(res.n_particles.min()),
                      "n_particles_max": int(res.n_particles.max())},
            "period_x_m": res.period_x,
            "displacement_scale": res.displacement_scale,
            "rms_relative_displacement_m": {
                "min": float(np.sqrt(res.msd.min())),
                "median": float(np.sqrt(np.median(res.msd))),
                "max": float(np.sqrt(res.msd.max()))},
            "decorrelation_rms_m": dws.decorrelation_rms(optics=optics),
            "n_rest_states": res.n_states,
            "phi_s": phi_s(taps, res.stage, initial if isinstance(initial, dict) else {}),
            "phi_s_gauge": phi_column(taps),
            "phi_s_by_gauge": phi_s_gauges(taps, res.stage,
                                           initial if isinstance(initial, dict) else {}),
        }
        out.update(aging_block(res))
        comp, curve = fit_compaction(taps, res.stage, "this run")
        out["compaction"] = comp
        trap = fit_trap.compare(contacts, out, opts.clock, opts.fit_time_scale)
        out["trap_model"] = trap.block
        try:
            summary_taps = run.summary.get("taps") or []
            summary_stages = run.summary.get("stages") or []
        except DataError:
            summary_taps, summary_stages = [], []
        out["at_rest"], out["controls"], control_messages = pack_controls(
            summary_taps, res.stage, summary_stages, readers.loaded_layer(run, res.stage))
        out["messages"] = messages + control_messages + run.notes
        figures = (_figures(run.layout.figures, opts, res, out, curve, contacts, trap)
                   if opts.figures else [])
        out["figures"] = [str(p.relative_to(run.root)) for p in figures]
        store.write_json_atomic(run.root / FIT_JSON, out)
        _write_h5(run, res)
    return store.jsonable(out), res


def describe(out: dict) -> list[str]:
    """The lines ``taplab fit`` prints about one run's fit (``out`` as :func:`fit_run` returns)."""
    trap = out.get("trap_model", {})
    lines = [f"fit: alpha = {fmt((out.get('alpha') or {}).get('value'))}, "
             f"beta = {fmt(out['beta'].get('value'))}, "
             f"dsigma/(mu sigma0) = {fmt(trap.get('dsigma_over_sigma0'))} "
             f"-> {Path(out['run']) / FIT_JSON}"]
    lines.extend(f"  note: {msg}" for msg in out.get("messages", []))
    within = out.get("beta_within_lags") or {}
    if within.get("t_w_left_out"):
        lines.append(f"  note: {len(within['t_w_left_out'])} tau beyond their longest lag "
                     f"(t_w = {', '.join(map(str, within['t_w_left_out']))}); without them "
                     f"beta = {interval(within.get('value'), within.get('ci95'))}")
    return lines


def _figures(fig_dir: Path, opts: FitOptions, res, out: dict, curve, contacts,
             trap: fit_trap.TrapComparison) -> list[Path]:
    """Figs. 1-3 from the DEM and the model comparison; returns the paths written."""
    figures = []
    fig_dir.mkdir(parents=True, exist_ok=True)
    figures.append(fit_figures.correlation_functions(res, fig_dir / "fit_g_tw.png"))
    curves = [tau_curve(out, f"this run, $\\phi_s$ = {fmt(out['phi_s'])}")]
    for other in opts.compare:
        try:
            o = store.read_json(Path(other) / FIT_JSON)
        except (OSError, ValueError) as exc:
            raise InputError("--compare", str(other), f"a run with fit.json ({exc})") from None
        curves.append(tau_curve(o, f"{Path(other).name}, $\\phi_s$ = {fmt(o.get('phi_s'))}"))
    figures.append(fit_figures.tau_vs_tw(curves, fig_dir / "fit_tau_tw.png"))
    comp_curves = [curve] if curve else []
    for other in opts.compare:
        c_o = compaction_curve_of(Path(other), Path(other).name)
        if c_o:
            comp_curves.append(c_o)
    if comp_curves:
        figures.append(fit_figures.compaction(comp_curves, fig_dir / "fit_compaction.png"))
    if contacts is not None:
        figures.append(fit_figures.model_comparison(
            contacts, trap.scores, fig_dir / "fit_trap_model.png", exp_fit=trap.exp_fit,
            force_models=trap.force_models))
    return figures


def _write_h5(run: RunData, res: aging.AgingResult) -> None:
    """Replace ``/fit`` of run.h5 with the g table and per-t_w fits."""
    with run.rewrite() as h5:
        if "fit" in h5:
            del h5["fit"]
        g = h5.create_group("fit")
        g.attrs["stage"] = res.stage
        g.attrs["method"] = res.method
        g.attrs["L_over_lstar"] = res.optics.L_over_lstar
        store.put(g, "t_w", res.tw, "1", "gentle taps before the first state of the pair")
        store.put(g, "lag", res.lag, "1", "taps between the two states")
        store.put(g, "g", res.g, "1", "synthetic speckle correlation, Eq. 1 of the paper")
        store.put(g, "g_err", res.g_err, "1", "sampling error of g over the probe particles")
        store.put(g, "X", res.X, "1", "k0^2 <dr^2> of the relative displacements")
        store.put(g, "msd", res.msd, "m^2", "mean-square relative displacement in the probe")
        store.put(g, "n_particles", res.n_particles, "1", "probe particles of each pair")
        tab = res.tau_table()
        store.put(g, "tau/t_w", np.asarray(tab["t_w"], float), "1", "waiting time")
        store.put(g, "tau/tau", np.asarray(tab["tau"], float), "1", "tau of the fit, in taps")
        store.put(g, "tau/tau_err", np.asarray(tab["tau_err"], float), "1", "standard error")
        store.put(g, "tau/alpha", np.asarray(tab["alpha"], float), "1", "stretching exponent")
