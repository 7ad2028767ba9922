"""``taplab fit RUN``: synthetic MSDWS, aging exponents, compaction laws and the trap model.

Reads ``RUN/run.h5`` (layout in :mod:`taplab.workflow.layout`), writes ``RUN/fit.json``, the
group ``/fit`` of ``run.h5`` and the figures ``RUN/figures/fit_*.png``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

HELP = "synthetic MSDWS g(t_w, t), tau(t_w), alpha, beta, compaction and trap-model fits"


def register(subparsers) -> None:
    """Add the ``fit`` subcommand."""
    from taplab.analysis.dws import DEFAULT_L_OVER_LSTAR, HENE_WAVELENGTH, WATER_INDEX

    p = subparsers.add_parser(
        "fit", help=HELP, description=(
            "Compute the two-time speckle correlation g(t_w, t) of the kept rest states of the "
            "probing (gentle) stage through the transmission-DWS slab formula, fit "
            "exp(-(t/tau)^alpha) per t_w and tau ~ t_w^beta, fit the compaction curve with "
            "Knight's inverse-logarithmic law and a stretched exponential, and confront the "
            "DEM's yield fraction with the trap model. Writes RUN/fit.json and "
            "RUN/figures/fit_*.png."),
        formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("run", type=Path, help="run directory (holds run.h5), or a sweep's "
                   "directory: every run in it is fitted and drawn in one tau(t_w) figure")
    p.add_argument("--stage", default=None,
                   help="name of the probing stage whose taps count as t_w; None picks the "
                        "stage of weakest tap amplitude that has kept rest states")
    p.add_argument("--wavelength", type=float, default=HENE_WAVELENGTH,
                   help="laser wavelength in vacuum [m] (He-Ne)")
    p.add_argument("--refractive-index", type=float, default=WATER_INDEX,
                   help="refractive index of the interstitial liquid (water)")
    p.add_argument("--L-over-lstar", dest="L_over_lstar", type=float,
                   default=DEFAULT_L_OVER_LSTAR,
                   help="cell thickness over transport mean free path (estimate for 45 um "
                        "glass in water through 2 mm: 8-15)")
    p.add_argument("--probe-height", type=float, default=1 / 3,
                   help="height of the probe slab centre over the pile height "
                        "(paper: 1 cm above the bottom of a 3 cm pile)")
    p.add_argument("--probe-thickness", type=float, default=6.0,
                   help="probe slab thickness [bead diameters]")
    p.add_argument("--wall-margin", type=float, default=2.0,
                   help="distance kept from non-periodic side walls [bead diameters]")
    p.add_argument("--period-x", type=float, default=None,
                   help="lateral box length along x [m]; None reads it from run.h5 or the "
                        "run parameters")
    p.add_argument("--periodic-y", action="store_true", default=None,
                   help="treat y as periodic too (no side-wall margin in y); None takes it "
                        "from the walls recorded in the run parameters")
    p.add_argument("--method", choices=("gaussian", "sinc"), default="gaussian",
                   help="displacements to X: k0^2 <dr^2> (gaussian) or the per-particle "
                        "isotropic phase factor (sinc, robust to a few large movers)")
    p.add_argument("--displacement-scale", default="1",
                   help="factor on the DEM's relative displacements before DWS, or 'hertz' "
                        "for (E/E_real)^(2/3) of the run's softened modulus (contact "
                        "deformation and slip scale as Hertz overlaps)")
    p.add_argument("--clock", choices=("taps", "continuous"), default="taps",
                   help="time of the trap model: discrete taps or the paper's continuous time")
    p.add_argument("--fit-time-scale", action="store_true",
                   help="also fit the number of taps per model time unit")
    p.add_argument("--compare", type=Path, nargs="*", default=(),
                   help="other run directories (other phi_s) drawn in the tau(t_w) figure; "
                        "their fit.json must exist")
    p.add_argument("--no-figures", action="store_true", help="write fit.json only")
    p.set_defaults(func=main)


def main(args: argparse.Namespace) -> int:
    """Run the fit stage; returns the exit code."""
    import h5py
    import numpy as np
    from taplab.analysis import aging, dws, fit_sweep, model_compare, sweeps
    from taplab.workflow import store
    from taplab.workflow.errors import ConfigError, InputError
    from taplab.workflow.layout import RunLayout

    found = sweeps.members(Path(args.run))
    if found:
        fit_sweep.fit_sweep(Path(args.run), found, args, main)
        return 0
    lay = RunLayout(Path(args.run))
    if not lay.h5.is_file():
        raise InputError("RUN", str(args.run), "a run directory holding run.h5")
    from taplab.workflow.rundir import holder

    pid = holder(lay)
    if pid is not None:
        raise ConfigError(f"another taplab process (pid {pid}) works on {args.run}; wait for it")
    optics = dws.Optics(wavelength=args.wavelength, refractive_index=args.refractive_index,
                        L_over_lstar=args.L_over_lstar)
    probe = dws.ProbeVolume(relative_height=args.probe_height, thickness_d=args.probe_thickness,
                            wall_margin_d=args.wall_margin)
    scale = args.displacement_scale
    if scale != "hertz":
        try:
            scale = float(scale)
        except ValueError:
            raise InputError("--displacement-scale", scale, "a number > 0 or 'hertz'") from None
    res = aging.analyse(lay.h5, optics, probe, stage=args.stage, period_x=args.period_x,
                        method=args.method, periodic_y=args.periodic_y,
                        displacement_scale=scale)
    messages = list(res.messages)
    with h5py.File(lay.h5, "r") as h5:
        taps = aging.read_taps(h5)
        contacts, m = model_compare.contacts_from_run(h5, taps, res.stage)
    messages += m
    out: dict = {
        "run": str(lay.root), "stage": res.stage, "method": res.method,
        "optics": optics.as_dict(),
        "probe": {"relative_height": probe.relative_height, "thickness_d": probe.thickness_d,
                  "wall_margin_d": probe.wall_margin_d,
                  "n_particles_min": int(res.n_particles.min()),
                  "n_particles_max": int(res.n_particles.max())},
        "period_x_m": res.period_x,
        "displacement_scale": res.displacement_scale,
        "rms_relative_displacement_m": {
            "min": float(np.sqrt(res.msd.min())), "median": float(np.sqrt(np.median(res.msd))),
            "max": float(np.sqrt(res.msd.max()))},
        "decorrelation_rms_m": dws.decorrelation_rms(optics=optics),
        "n_rest_states": res.n_states,
        "phi_s": _phi_s(taps, res.stage, _initial_state(lay)),
    }
    out.update(_aging_block(res))
    hertz = None
    if res.displacement_scale == 1.0 and scale != "hertz":
        # The raw DEM and its Hertz-rescaled reading side by side (the softened modulus makes
        # every displacement (E_real/E)^(2/3) too large, see dws.hertz_displacement_scale).
        try:
            hertz = aging.analyse(lay.h5, optics, probe, stage=res.stage,
                                  period_x=args.period_x, method=args.method,
                                  periodic_y=args.periodic_y, displacement_scale="hertz")
        except InputError as exc:
            out["hertz_rescaled"] = {"available": False, "message": str(exc)}
        else:
            out["hertz_rescaled"] = {"displacement_scale": hertz.displacement_scale,
                                     **_aging_block(hertz)}

    comp, curve = _compaction(taps, res.stage, "this run")
    out["compaction"] = comp

    trap, scores, exp_fit, force_models = _trap_block(contacts, out, args)
    out["trap_model"] = trap
    out["messages"] = messages

    figures = [] if args.no_figures else _figures(lay, args, res, hertz, out, curve, contacts,
                                                  scores, exp_fit, force_models)
    out["figures"] = [str(p.relative_to(lay.root)) for p in figures]
    store.write_json_atomic(lay.root / "fit.json", out)
    _write_h5(lay.h5, res)
    print(f"fit: alpha = {fmt((out['alpha'] or {}).get('value'))}, "
          f"beta = {fmt(out['beta'].get('value'))}, "
          f"dsigma/(mu sigma0) = {fmt(trap.get('dsigma_over_sigma0'))} "
          f"-> {lay.root / 'fit.json'}")
    hz = out.get("hertz_rescaled", {})
    if "alpha" in hz:
        print(f"  Hertz-rescaled (x {hz['displacement_scale']:.3g}): alpha = "
              f"{fmt(hz['alpha'].get('value'))}, beta = {fmt(hz['beta'].get('value'))}")
    for msg in messages:
        print(f"  note: {msg}")
    return 0


def _trap_block(contacts, out: dict, args: argparse.Namespace):
    """The trap model against the DEM: fits, prediction, hypothesis checks (JSON-ready)."""
    from taplab.analysis import model_compare
    from taplab.workflow.errors import ConfigError, InputError

    trap: dict = {}
    scores = []
    exp_fit = None
    force_models = None
    if contacts is not None:
        for key, fn in (
            ("paper_fit", lambda: model_compare.fit_paper_model(
                contacts, clock=args.clock, fit_time_scale=args.fit_time_scale)),
            ("parameter_free", lambda: model_compare.predict_parameter_free(
                contacts, clock=args.clock)),
        ):
            try:
                s = fn()
            except (InputError, ConfigError) as exc:
                trap[key] = {"available": False, "message": str(exc)}
                continue
            scores.append(s)
            trap[key] = s.as_dict()
        hyp: dict = {}
        for key, fn in (
            ("omega_exponential", lambda: model_compare.check_exponential_yield(contacts)),
            ("tangential_uniform", lambda: model_compare.check_uniform_tangential(
                contacts.rej_ratio if contacts.rej_ratio is not None else [])),
            ("tau_tracks_inverse_F", lambda: _tau_vs_F(out, contacts)),
        ):
            try:
                hyp[key] = fn()
            except (InputError, ConfigError) as exc:
                hyp[key] = {"available": False, "message": str(exc)}
        trap["hypotheses"] = hyp
        exp_fit = hyp.get("omega_exponential")
        if "paper_fit" in trap and "dsigma_over_sigma0" in trap["paper_fit"]:
            trap["dsigma_over_sigma0"] = trap["paper_fit"]["dsigma_over_sigma0"]
            trap["dsigma_over_sigma0_ci95"] = trap["paper_fit"]["dsigma_over_sigma0_ci95"]
            trap["first_tap"] = model_compare.first_tap_check(contacts,
                                                              trap["dsigma_over_sigma0"])
            try:
                trap["model_exponents"] = model_compare.model_exponents(
                    trap["dsigma_over_sigma0"], clock=args.clock)
            except (InputError, ConfigError) as exc:
                trap["model_exponents"] = {"available": False, "message": str(exc)}
            if contacts.force_counts is not None:
                try:
                    fd = model_compare.force_distributions(
                        contacts, trap["dsigma_over_sigma0"], clock=args.clock)
                except (InputError, ConfigError) as exc:
                    fd = {"available": False, "message": str(exc)}
                trap["force_distributions"] = fd
                if "t_w" in fd:
                    force_models = {int(t): d for t, d in zip(fd["t_w"], fd["density"],
                                                              strict=True)}
    else:
        trap["available"] = False
    trap.setdefault("dsigma_over_sigma0", None)
    return trap, scores, exp_fit, force_models


def _figures(lay, args: argparse.Namespace, res, hertz, out: dict, curve, contacts, scores,
             exp_fit, force_models) -> list[Path]:
    """Figs. 1-3 from the DEM and the model comparison; returns the paths written."""
    from taplab.analysis import fit_figures
    from taplab.workflow import store
    from taplab.workflow.errors import InputError

    figures = []
    lay.figures.mkdir(parents=True, exist_ok=True)
    figures.append(fit_figures.correlation_functions(res, lay.figures / "fit_g_tw.png"))
    curves = [tau_curve(out, f"this run, $\\phi_s$ = {fmt(out['phi_s'])}")]
    if hertz is not None:
        figures.append(fit_figures.correlation_functions(
            hertz, lay.figures / "fit_g_tw_hertz.png"))
        curves.append(tau_curve(out["hertz_rescaled"], "this run, Hertz-rescaled"))
    for other in args.compare:
        try:
            o = store.read_json(Path(other) / "fit.json")
        except (OSError, ValueError) as exc:
            raise InputError("--compare", str(other), f"a run with fit.json ({exc})"
                             ) from None
        curves.append(tau_curve(o, f"{Path(other).name}, $\\phi_s$ = {fmt(o.get('phi_s'))}"))
    figures.append(fit_figures.tau_vs_tw(curves, lay.figures / "fit_tau_tw.png"))
    comp_curves = [curve] if curve else []
    for other in args.compare:
        c_o = compaction_curve_of(Path(other), Path(other).name)
        if c_o:
            comp_curves.append(c_o)
    if comp_curves:
        figures.append(fit_figures.compaction(comp_curves,
                                              lay.figures / "fit_compaction.png"))
    if contacts is not None:
        figures.append(fit_figures.model_comparison(
            contacts, scores,
            lay.figures / "fit_trap_model.png", exp_fit=exp_fit,
            force_models=force_models))
    return figures


def _tau_vs_F(out: dict, contacts) -> dict:
    """tau against 1/F, on the raw analysis or, if its tau is not measured, the rescaled one."""
    from taplab.analysis import model_compare

    for key, block in (("raw", out), ("hertz_rescaled", out.get("hertz_rescaled", {}))):
        tab = block.get("tau", {})
        if sum(1 for t in tab.get("t_w", []) if t > 0) >= 3:
            r = model_compare.check_tau_tracks_inverse_F(tab["t_w"], tab["tau"],
                                                          tab["tau_err"], contacts.tw,
                                                          contacts.F)
            return {"tau_from": key, **r}
    return model_compare.check_tau_tracks_inverse_F([], [], [], contacts.tw, contacts.F)


def _aging_block(res) -> dict:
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


def _initial_state(lay) -> dict:
    """The pack before the first tap (``initial`` of summary.json; empty if unknown)."""
    from taplab.workflow import store

    try:
        initial = store.read_json(lay.summary).get("initial")
    except (OSError, ValueError, AttributeError):
        return {}
    return initial if isinstance(initial, dict) else {}


def _phi_s(taps: dict, stage: str, initial: dict | None = None) -> float | None:
    """Packing fraction reached when the probing stage starts.

    If the probing stage is the first one (no strong taps), that is the prepared pack's,
    ``initial`` (summary.json), when known.
    """
    import numpy as np

    col = "phi_bulk" if "phi_bulk" in taps else "phi_surface" if "phi_surface" in taps else None
    if col is None or "stage" not in taps:
        return None
    st = np.asarray(taps["stage"]) == stage
    idx = np.nonzero(st)[0]
    if idx.size == 0:
        return None
    if idx[0] == 0 and initial and initial.get(col) is not None:
        return float(initial[col])
    i = idx[0] - 1 if idx[0] > 0 else idx[0]
    v = float(np.asarray(taps[col])[i])
    return v if np.isfinite(v) else None


def compaction_curve_of(run: Path, label: str) -> dict | None:
    """The compaction curve (with its fits) of another run, for a figure of several runs.

    ``None`` if the run has no readable ``run.h5`` or no phi column.
    """
    import h5py
    from taplab.analysis import aging

    try:
        with h5py.File(Path(run) / "run.h5", "r") as h5:
            taps = aging.read_taps(h5)
    except OSError:
        return None
    return _compaction(taps, _probing_stage_of(taps), label)[1]


def _probing_stage_of(taps: dict) -> str | None:
    """Weakest-amplitude stage of a tap table (for runs drawn with --compare)."""
    import numpy as np

    if "stage" not in taps or "amplitude_m" not in taps or not len(taps["stage"]):
        return None
    names = np.asarray(taps["stage"]).astype(str)
    amp = np.asarray(taps["amplitude_m"], float)
    return str(names[int(np.nanargmin(amp))])


def _compaction(taps: dict, stage: str | None, label: str):
    """Fit the compaction laws to phi(n) of the taps before the probing stage (or all).

    Returns the JSON block and the figure's curve (``None`` without a phi column).
    """
    import numpy as np
    from taplab.analysis import fits
    from taplab.workflow.errors import InputError

    col = "phi_bulk" if "phi_bulk" in taps else "phi_surface" if "phi_surface" in taps else None
    if col is None:
        return {"available": False, "message": "no phi column in /taps"}, None
    phi = np.asarray(taps[col], dtype=float)
    n_all = np.arange(1, len(phi) + 1, dtype=float)
    names = np.asarray(taps.get("stage", np.array([stage] * len(phi)))).astype(str)
    pre = names != stage
    use = pre if pre.sum() >= fits.MIN_COMPACTION_POINTS else np.ones(len(phi), bool)
    use &= np.isfinite(phi)
    out: dict = {"column": col, "taps": "before the probing stage" if use is pre else "all",
                 "n_taps": int(use.sum())}
    results = {}
    for key, fn in (("knight", fits.fit_knight), ("stretched", fits.fit_compaction_stretched)):
        try:
            r = fn(n_all[use], phi[use])
        except InputError as exc:
            out[key] = {"success": False, "message": str(exc)}
            continue
        results[key] = r
        out[key] = r.as_dict()
    first_probe = np.nonzero(~pre)[0]
    curve = {"n": n_all, "phi": phi, "label": f"{label} ({col})", "fits": results,
             "n_fit": n_all[use], "n_probe": float(n_all[first_probe[0]])
             if first_probe.size else None}
    return out, curve


def _write_h5(path: Path, res) -> None:
    """Replace ``/fit`` of run.h5 with the g table and per-t_w fits (copy, edit, rename)."""
    import shutil

    import h5py
    import numpy as np
    from taplab.workflow.store import atomic_path, put

    with atomic_path(path) as tmp:
        shutil.copyfile(path, tmp)
        with h5py.File(tmp, "a") as h5:
            if "fit" in h5:
                del h5["fit"]
            g = h5.create_group("fit")
            g.attrs["stage"] = res.stage
            g.attrs["method"] = res.method
            g.attrs["L_over_lstar"] = res.optics.L_over_lstar
            put(g, "t_w", res.tw, "1", "gentle taps before the first state of the pair")
            put(g, "lag", res.lag, "1", "taps between the two states")
            put(g, "g", res.g, "1", "synthetic speckle correlation, Eq. 1 of the paper")
            put(g, "g_err", res.g_err, "1", "sampling error of g over the probe particles")
            put(g, "X", res.X, "1", "k0^2 <dr^2> of the relative displacements")
            put(g, "msd", res.msd, "m^2", "mean-square relative displacement in the probe")
            put(g, "n_particles", res.n_particles, "1", "probe particles of each pair")
            tab = res.tau_table()
            put(g, "tau/t_w", np.asarray(tab["t_w"], float), "1", "waiting time")
            put(g, "tau/tau", np.asarray(tab["tau"], float), "1", "tau of the fit, in taps")
            put(g, "tau/tau_err", np.asarray(tab["tau_err"], float), "1", "standard error")
            put(g, "tau/alpha", np.asarray(tab["alpha"], float), "1", "stretching exponent")
