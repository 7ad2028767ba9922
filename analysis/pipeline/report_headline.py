"""The headline of a report: a run's numbers beside the paper's and the trap model's.

Kabla & Debrégeas (PRL 2004) measure, in a water-saturated pile of 45 µm glass beads tapped
gently (50 nm at 1 kHz) after a compaction by strong taps (300 nm): speckle correlations
``g(t_w, t)`` that are stretched exponentials of exponent ``alpha ≈ 0.8 ± 0.2`` whatever the
packing fraction ``phi_s``, and a time ``tau ~ t_w^(1.2 ± 0.2)`` growing over five decades,
reset by a few strong taps; gentle taps do not compact the pile (except very loose packs).
Their trap model, at ``x = dsigma/(mu sigma0) = 1/20`` (Fig. 4), gives a time between yields
``1/F ~ t_w^0.95`` and ``tau ~ t_w^1.08 .. t_w^1.31`` depending on the level that defines
``tau`` (:func:`taplab.analysis.trap.figures.measure_exponents`).

:func:`run_headline` builds the rows from what a run directory holds (``params.json``,
``summary.json``, ``fit.json``) as plain mappings; a number that cannot be given is "not
measured", with the reason ``fit.json`` gives. Aggregated ``fit.json`` files (``K_mean`` and
``K_sem`` keys, e.g. over replicas) are shown as mean ± sem.
:func:`taplab.analysis.pipeline.report_numbers.headline_html` writes the table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from taplab.analysis.compaction import phi_column
from taplab.analysis.compaction import phi_s as phi_s_of
from taplab.analysis.pipeline.numtext import interval, is_number, num
from taplab.analysis.pipeline.packs import TW_COMPARE, tau_at
from taplab.analysis.pipeline.report_numbers import (
    AGGREGATE_NAMES,
    Row,
    RowGroup,
    Sources,
    aggregated,
    aggregated_series,
    first_block,
    fractions,
    get,
    missing,
    other_aggregates,
    probing_stage,
    series,
    si,
    slip_thresholds,
    stage_params,
    strong_stage,
    taps_of,
)
from taplab.analysis.pipeline.report_stages import StageRun, by_stage, probe_index, stage_runs

#: A null-tap stage passes its control when its mean F is below this fraction of the
#: gentle taps' mean F (a tap of amplitude 0 should make next to nothing slide).
NULL_MAX_RATIO = 0.1

#: Gravity [m/s^2], for the Gamma of the paper's taps.
G = 9.81

# The paper's values (Kabla & Debrégeas, PRL 2004) and the trap model's (its Fig. 4).
PAPER_F = ("not measured: the speckle gives τ, which is ∝ 1/F if the yields are uniform in "
           "space and of one size")
MODEL_F = "1/F ~ t_w^0.95 at x = 1/20 (Fig. 4): F decays about as 1/t_w"
PAPER_ALPHA = "≈ 0.8 ± 0.2, independent of φ_s"
PAPER_BETA = "1.2 ± 0.2: τ ~ t_w^β over five decades of τ"
MODEL_BETA = "1.08–1.31 at x = 1/20, by the level that defines τ (0.9 … 1/e); 1/F: 0.95"
PAPER_TAU = "Fig. 3: grows as t_w^1.2, rather insensitive to φ_s"
PAPER_X = "1/20 in Fig. 4"
MODEL_X = "x < 1: the contacts age; x ≥ 1: the dynamics is stationary"
PAPER_PHI = "several φ_s, above random close packing (0.64): the pile crystallises"
PAPER_COMPACTION = "no significant change of φ, except in very loose packs"
MODEL_COMPACTION = "geometry frozen: only the forces evolve"
PAPER_RESET = "a few strong taps reset the dynamics at once"
MODEL_RESET = "strong taps (x ≥ 1) renew the force distribution: F back to its first value"
PAPER_E = "glass beads"
PAPER_CYCLES = "100 (a 1 kHz square wave for 100 ms)"
PAPER_WINDOW = ("a 30 × 10 × 2 mm cell (height × width × thickness, ≈ 670 × 220 × 44 "
                "diameters), the laser 2 cm below the surface")
PAPER_BEADS = "45 ± 2 µm glass beads in water; ≈ 8 × 10⁶ if the cell is full (estimate)"


def _gamma_of_square_wave(amplitude_m: float, frequency_hz: float = 1000.0) -> float:
    """Gamma of the fundamental of a square wave of ``amplitude_m``: (4/pi) A (2 pi f)^2 / g."""
    return 4 / math.pi * amplitude_m * (2 * math.pi * frequency_hz) ** 2 / G


PAPER_GAMMA_GENTLE = (f"50 nm square wave at 1 kHz (Γ of its fundamental ≈ "
                      f"{_gamma_of_square_wave(50e-9):.2f})")
PAPER_GAMMA_STRONG = (f"300 nm (Γ of the fundamental ≈ {_gamma_of_square_wave(300e-9):.2f})")


# ------------------------------------------------------------------------------ rows


def _fit_reason(src: Sources, block: Any = None) -> str:
    if not src.fit:
        return src.no_fit or "no fit.json: run taplab fit"
    msg = get(block, "message") if block is not None else None
    return str(msg) if msg else ""


def yield_rows(src: Sources, gentle: Sequence[Mapping[str, Any]]) -> list[Row]:
    """F per gentle tap (and per slip threshold, when summary.json records them)."""
    q = "yield fraction F per gentle tap"
    trap = src.fit.get("trap_model") or {}
    first_model = get(trap, "first_tap", "F_first_model")
    model = MODEL_F + (f"; first tap at this run's x: {num(first_model)}"
                       if is_number(first_model) else "")
    agg = aggregated_series(src.fit) or aggregated(src.fit, *AGGREGATE_NAMES["F"])
    if agg:
        return [Row(q, agg, PAPER_F, model)]
    values = fractions(gentle)
    if not values:
        why = ("summary.json has no per-tap table" if not taps_of(src.summary) else
               "no gentle taps in summary.json" if not gentle else
               "no yield fraction per tap: run taplab analyze")
        return [missing(q, why, PAPER_F, model)]
    rows = [Row(q, series(values), PAPER_F, model)]
    for slip in slip_thresholds(gentle):
        v = fractions(gentle, slip=slip)
        if v:
            rows.append(Row(f"F, contacts slid by more than {slip} m", series(v)))
    return rows


def _exponent_row(src: Sources, key: str, quantity: str, paper: str, model: str,
                  block: Any) -> Row:
    agg = aggregated(src.fit, *AGGREGATE_NAMES.get(key, (key,)))
    if agg:
        return Row(quantity, agg, paper, model)
    value = get(block, "value")
    if not is_number(value):
        return missing(quantity, _fit_reason(src, block) or f"no {key} in fit.json", paper,
                        model)
    return Row(quantity, interval(value, get(block, "ci95")), paper, model,
               "95 % interval in brackets")


def exponent_rows(src: Sources) -> list[Row]:
    """alpha and beta of the run's aging analysis, beside the paper's and the model's."""
    expo = get(src.fit, "trap_model", "model_exponents") or {}
    rng = expo.get("alpha_range")
    m_alpha = ""
    if is_number(expo.get("alpha_mean")):
        m_alpha = f"{num(expo['alpha_mean'], 2)}"
        if isinstance(rng, list) and len(rng) == 2:
            m_alpha += f" (range {num(rng[0], 2)}–{num(rng[1], 2)})"
        m_alpha += " at this run's x"
    m_beta = MODEL_BETA + (f"; at this run's x: {interval(expo['beta'], expo.get('beta_ci95'))}"
                           if is_number(expo.get("beta")) else "")
    return [_exponent_row(src, "alpha", "α, stretching exponent of g(t_w, t)", PAPER_ALPHA,
                          m_alpha, src.fit.get("alpha")),
            _exponent_row(src, "beta", "β, τ ~ t_w^β", PAPER_BETA, m_beta,
                          src.fit.get("beta"))]


def tau_rows(src: Sources) -> list[Row]:
    """tau at the waiting times of :data:`TW_COMPARE`, interpolated in the measured tau(t_w)."""
    tab = src.fit.get("tau") if isinstance(src.fit.get("tau"), Mapping) else {}
    expo = get(src.fit, "trap_model", "model_exponents") or {}
    rows = []
    for tw in TW_COMPARE:
        q = f"τ at t_w = {tw} gentle taps"
        model = ""
        if isinstance(expo.get("t_w"), list) and tw in expo["t_w"]:
            model = f"{num(expo['tau'][expo['t_w'].index(tw)])} taps at this run's x"
        agg = (aggregated(src.fit, *AGGREGATE_NAMES["tau"], key=str(tw))
               or aggregated(src.fit, *AGGREGATE_NAMES[f"tau{tw}"]))
        if agg:
            rows.append(Row(q, agg, PAPER_TAU, model))
            continue
        if not src.fit:
            rows.append(missing(q, _fit_reason(src), PAPER_TAU, model))
            continue
        value = tau_at(tab, tw)
        tws = [t for t, v in zip(tab.get("t_w", []), tab.get("tau", []), strict=False)
               if is_number(v) and v > 0 and t > 0]
        if value is None:
            unsuccessful = tab.get("unsuccessful") or {}
            why = (unsuccessful.get(str(tw)) if isinstance(unsuccessful, Mapping) else None) \
                or (f"t_w = {tw} lies outside the waiting times with a measured τ "
                    f"({min(tws)} … {max(tws)})" if tws else
                    "no τ measured: " + (_fit_reason(src, src.fit.get("beta"))
                                         or "no g(t_w, t) fitted"))
            rows.append(missing(q, str(why), PAPER_TAU, model))
            continue
        remark = "interpolated (log-log) between the measured t_w"
        if tw in tab.get("t_w", []):
            i = tab["t_w"].index(tw)
            ci = get(tab, "tau_ci95")
            remark = "measured; 95 % interval in brackets"
            text = interval(value, ci[i] if isinstance(ci, list) and i < len(ci) else None)
            lag = tab.get("max_lag", [])
            if i < len(lag) and is_number(lag[i]) and value > lag[i]:
                remark = f"beyond the longest lag measured ({lag[i]} taps): extrapolated"
        else:
            text = num(value)
        rows.append(Row(q, f"{text} taps", PAPER_TAU, model, remark))
    return rows


def x_row(src: Sources) -> Row:
    """The trap model's x = dsigma/(mu sigma0) fitted to F(t_w)."""
    q = "trap model x = δσ/(μ σ0)"
    agg = aggregated(src.fit, *AGGREGATE_NAMES["x"])
    if agg:
        return Row(q, agg, PAPER_X, MODEL_X)
    trap = src.fit.get("trap_model")
    value = get(trap, "dsigma_over_sigma0")
    if is_number(value):
        return Row(q, interval(value, get(trap, "dsigma_over_sigma0_ci95")), PAPER_X, MODEL_X,
                   "fitted to F(t_w) of the gentle taps; 95 % interval in brackets")
    if not src.fit:
        why = _fit_reason(src)
    elif not isinstance(trap, Mapping) or trap.get("available") is False:
        why = "no yield fractions to fit: run taplab analyze, then taplab fit"
    else:
        why = str(get(trap, "paper_fit", "message") or "the model was not fitted")
    return missing(q, why, PAPER_X, MODEL_X)


def _columns(taps: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {"stage": np.array([str(t.get("stage")) for t in taps])}
    for key in ("phi_bulk", "phi_surface"):
        if any(is_number(t.get(key)) for t in taps):
            out[key] = np.array([float(t[key]) if is_number(t.get(key)) else np.nan
                                 for t in taps])
    return out


def phi_rows(src: Sources, stage: str | None, gentle: Sequence[Mapping[str, Any]]) -> list[Row]:
    """phi_s, and how much the gentle taps compacted the pile (from the tap table alone)."""
    q = "φ_s, packing fraction when the gentle taps start"
    agg = aggregated(src.fit, *AGGREGATE_NAMES["phi_s"])
    taps = taps_of(src.summary)
    initial = src.summary.get("initial")
    columns = _columns(taps)
    start = (phi_s_of(columns, stage, initial if isinstance(initial, dict) else {})
             if stage is not None and taps else None)
    value, remark = src.fit.get("phi_s"), "from fit.json"
    if not is_number(value):
        value, remark = start, "from the tap table of summary.json"
    rows = [Row(q, agg, PAPER_PHI) if agg else
            Row(q, num(value, 4), PAPER_PHI, "", remark) if is_number(value)
            else missing(q, "no packing fraction in summary.json or fit.json", PAPER_PHI)]
    q = "compaction by the gentle taps, Δφ"
    col = phi_column(columns)
    phis = [float(t[col]) for t in gentle if col and is_number(t.get(col))]
    if is_number(start) and phis:
        rows.append(Row(q, f"{phis[-1] - float(start):+.2g} over {len(phis)} taps "
                        f"(φ {num(start, 4)} → {num(phis[-1], 4)})", PAPER_COMPACTION,
                        MODEL_COMPACTION, f"{col} of summary.json"))
    elif not agg:
        rows.append(missing(q, "no packing fraction of the gentle taps in summary.json",
                            PAPER_COMPACTION, MODEL_COMPACTION))
    return rows


def reset_row(src: Sources, stage: str | None) -> Row | None:
    """F of the gentle taps after a reset stage, against F of the first gentle taps."""
    taps = taps_of(src.summary)
    kinds = [t.get("stage") for t in taps]
    if "reset" not in kinds or stage is None:
        return None
    q = "reset by strong taps"
    first_reset = kinds.index("reset")
    before = fractions([t for t in taps[:first_reset] if t.get("stage") == stage])
    after = fractions([t for t in taps[first_reset:] if t.get("stage") == stage])
    n_reset = kinds.count("reset")
    if not before or not after:
        return missing(q, f"{n_reset} reset tap(s), but no gentle taps with a yield fraction "
                        "after them to tell whether F came back", PAPER_RESET, MODEL_RESET)
    return Row(q, f"F = {num(after[0])} at the first gentle tap after the reset, against "
               f"{num(before[0])} at the first gentle tap and {num(before[-1])} at the last "
               "before it", PAPER_RESET, MODEL_RESET)


def _gamma_rows(src: Sources, stage: str | None, probe: Mapping[str, Any]) -> list[Row]:
    rows = []
    strong = strong_stage(src)
    for label, kind, paper in (("Γ of the gentle taps", stage, PAPER_GAMMA_GENTLE),
                               ("Γ of the strong taps", strong, PAPER_GAMMA_STRONG)):
        st = probe if kind == stage and probe else stage_params(src, kind)
        taps = [t for t in taps_of(src.summary) if t.get("stage") == kind]
        gamma = st.get("gamma", taps[0].get("gamma") if taps else None)
        amp = st.get("amplitude_m", taps[0].get("amplitude_m") if taps else None)
        if is_number(gamma):
            rows.append(Row(label, f"{num(gamma)} ({si(amp, 'm')}, stage {kind})", paper))
        else:
            rows.append(missing(label, "no stage of that kind" if kind is None else
                                 "no Γ recorded", paper))
    return rows


def stage_rows(src: Sources, runs: Sequence[StageRun], probe: int | None) -> list[Row]:
    """The rows that depend on the stage: the beads' modulus, the time step, the tap length.

    Each shows the probe's value, and the other stages' where they ran at another
    (:func:`~taplab.analysis.pipeline.report_stages.by_stage`); without stages in
    ``params.json``, the scene's.
    """
    scene = src.params.get("scene") if isinstance(src.params.get("scene"), Mapping) else {}
    beads, vib = (scene.get(k) or {} for k in ("beads", "vibration"))
    e_real = beads.get("youngs_modulus_real_pa")
    rows = []
    mine = next((r for r in runs if r.index == probe), None)
    e_text = by_stage(runs, probe, lambda r: si(r.youngs_modulus_pa, "Pa")
                      if is_number(r.youngs_modulus_pa) else None)
    e = mine.youngs_modulus_pa if mine else None
    if e_text is None and is_number(beads.get("youngs_modulus_pa")):
        e, e_text = beads["youngs_modulus_pa"], si(beads["youngs_modulus_pa"], "Pa")
    if e_text is not None:
        if is_number(e_real) and is_number(e) and e > 0:
            one = ";" not in e_text
            e_text += (f" (real {si(e_real, 'Pa')}, softened {e_real / e:,.0f} ×)" if one else
                       f"; real {si(e_real, 'Pa')}: the probe's softened {e_real / e:,.0f} ×")
        elif is_number(e_real):  # several moduli, and no probe to name: the real one apart
            e_text += f"; real {si(e_real, 'Pa')}"
        rows.append(Row("Young's modulus E of the beads", e_text, PAPER_E,
                        why="contact overlaps scale as E^(-2/3) (Hertz); the displacement "
                            "per gentle tap does not (docs/aging-analysis.md)"))

    def dt_of(r: StageRun) -> str | None:
        if not is_number(r.timestep_s):
            return None
        text = si(r.timestep_s, "s")
        extra = [f"{r.steps_per_period:,} per period"] if r.steps_per_period else []
        if is_number(r.rayleigh_time_s):
            extra.append(f"{r.timestep_s / r.rayleigh_time_s:.2g} of the Rayleigh time "
                         f"{si(r.rayleigh_time_s, 's')}")
        return text + (f" ({'; '.join(extra)})" if extra else "")

    dt_text = by_stage(runs, probe, dt_of)
    if dt_text is not None:
        t_real = beads.get("rayleigh_time_real_s")
        rows.append(Row("DEM time step", dt_text, f"the glass beads' Rayleigh time: "
                        f"{si(t_real, 's')}" if is_number(t_real) else "",
                        why="a whole fraction of the vibration period, at most dt_fraction "
                            "of the Rayleigh time at the stage's modulus (t_R ~ E^(-1/2))"))
    cycles = by_stage(runs, probe, lambda r: str(r.cycles) if r.cycles else None)
    if cycles is None and is_number(vib.get("cycles")):
        cycles = str(vib["cycles"])
    if cycles is not None:
        text = f"{cycles}{';' if ';' in cycles else ''} at {si(vib.get('frequency_hz'), 'Hz')}"
        if vib.get("waveform"):
            text += f", {vib['waveform']} wave"
            if vib["waveform"] == "square" and vib.get("harmonics") == 1:
                text += " reduced to its fundamental"
            elif vib["waveform"] == "square" and is_number(vib.get("harmonics")):
                text += f" of {vib['harmonics']} odd harmonics"
        rows.append(Row("vibration cycles per tap", text, PAPER_CYCLES))
    return rows


def condition_rows(src: Sources, stage: str | None,
                   gentle: Sequence[Mapping[str, Any]] = ()) -> list[Row]:
    """Gamma of the gentle and strong taps, and the run's scaling against the experiment.

    ``gentle`` are the probing taps (their ``stage_index`` tells the probe among several
    stages of its kind). The rows that depend on the stage show the probe's value, and
    the other stages' where they differ (:func:`stage_rows`).
    """
    scene = src.params.get("scene") if isinstance(src.params.get("scene"), Mapping) else {}
    beads, cell = (scene.get(k) or {} for k in ("beads", "cell"))
    runs = stage_runs(src.params)
    probe = probe_index(runs, stage, gentle)
    stages = src.params.get("stages")
    entry = (stages[probe] if probe is not None and isinstance(stages, list)
             and isinstance(stages[probe], Mapping) else {})
    rows = [*_gamma_rows(src, stage, entry), *stage_rows(src, runs, probe)]
    d = beads.get("diameter_m")
    lx, ly, h = cell.get("window_x_m"), cell.get("window_y_m"), cell.get("fill_height_m")
    if is_number(lx) and is_number(ly):
        walls = cell.get("walls") if isinstance(cell.get("walls"), list) else []
        text = f"{si(lx, 'm')} × {si(ly, 'm')}"
        if is_number(d) and d > 0:
            text += f" ({lx / d:.3g} × {ly / d:.3g} diameters"
            text += f", filled {h / d:.3g} high)" if is_number(h) else ")"
        if walls:
            periodic = [a for a in "xy" if not any(str(w).startswith(a) for w in walls)]
            text += ("; periodic in " + " and ".join(periodic)) if periodic else ""
        rows.append(Row("simulated window", text, PAPER_WINDOW))
    n = src.summary.get("n_particles", cell.get("n_particles_used"))
    if is_number(n):
        text = f"{int(n)}"
        if is_number(d):
            text += f" beads of {si(d, 'm')}"
            if is_number(beads.get("diameter_std_m")):
                text += f" ± {si(beads['diameter_std_m'], 'm')}"
        fluid = get(scene, "fluid", "kind")
        text += f" in {fluid}" if fluid else ""
        rows.append(Row("beads", text, PAPER_BEADS))
    return rows


def control_rows(src: Sources, stage: str | None,
                 gentle: Sequence[Mapping[str, Any]]) -> list[Row]:
    """The controls: a null-tap stage against the gentle taps, and summary.json's own."""
    rows = []
    null = [t for t in taps_of(src.summary) if t.get("stage") == "null"]
    if null:
        q = "null taps (amplitude 0): F against the gentle taps'"
        f0, f1 = fractions(null), fractions(gentle)
        if not f0 or not f1:
            rows.append(missing(q, "no yield fraction of the null or the gentle taps: run "
                                 "taplab analyze"))
        else:
            m0, m1 = float(np.mean(f0)), float(np.mean(f1))
            ratio = m0 / m1 if m1 > 0 else math.inf
            why = [f"passes when below {NULL_MAX_RATIO:g} × the gentle F"]
            for slip in slip_thresholds(null):
                a, b = fractions(null, slip=slip), fractions(gentle, slip=slip)
                if a and b:
                    why.append(f"slid by more than {slip} m: {num(float(np.mean(a)))} against "
                               f"{num(float(np.mean(b)))}")
            rows.append(Row(q, f"mean F {num(m0)} ({len(f0)} taps) against {num(m1)} for "
                            f"{stage}: ratio {num(ratio, 2)}", "", "F = 0 without taps",
                            "; ".join(why), True, ratio < NULL_MAX_RATIO))
    controls = src.summary.get("controls")
    items = (controls.items() if isinstance(controls, Mapping) else
             ((c.get("name", f"control {i}"), c) for i, c in enumerate(controls)
              if isinstance(c, Mapping)) if isinstance(controls, list) else ())
    for name, c in items:
        if not isinstance(c, Mapping):
            rows.append(Row(str(name), str(c)))
            continue
        passed = c.get("passed", c.get("pass"))
        rest = ", ".join(f"{k} = {v if isinstance(v, str) else num(v)}" for k, v in c.items()
                         if k not in ("passed", "pass", "name") and not isinstance(v, Mapping))
        rows.append(Row(str(name), rest or "—", passed=passed if isinstance(passed, bool)
                        else None))
    return rows


def run_headline(src: Sources) -> list[RowGroup]:
    """The headline table of one run (or of an aggregated ``fit.json``), by groups."""
    stage = probing_stage(src)
    gentle = first_block(taps_of(src.summary), stage)
    result = [*yield_rows(src, gentle), *exponent_rows(src), *tau_rows(src), x_row(src),
              *phi_rows(src, stage, gentle)]
    reset = reset_row(src, stage)
    if reset is not None:
        result.append(reset)
    groups = [RowGroup("This run against the paper", result)]
    conditions = condition_rows(src, stage, gentle)
    if conditions:
        groups.append(RowGroup("Conditions and scaling", conditions))
    controls = control_rows(src, stage, gentle)
    if controls:
        groups.append(RowGroup("Controls", controls))
    extra = other_aggregates(src.fit)
    if extra is not None:
        groups.append(extra)
    return groups
