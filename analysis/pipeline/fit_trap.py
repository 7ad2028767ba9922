"""The ``trap_model`` block of ``fit.json``: the trap model confronted with one run's DEM.

Its fits, its parameter-free prediction and the checks of its hypotheses
(:mod:`taplab.analysis.model_compare`, :mod:`taplab.analysis.model_runs`) on what
``taplab analyze`` measured; each part that cannot be computed says why instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from taplab.analysis import model_compare, model_runs
from taplab.analysis.model_compare import DEMContacts
from taplab.workflow.errors import ConfigError, InputError


@dataclass
class TrapComparison:
    """The ``trap_model`` block and what the figure of the comparison draws.

    Attributes
    ----------
    block
        JSON-ready block of ``fit.json``.
    scores
        The model curves scored against the DEM (paper fit, parameter-free prediction).
    exp_fit
        The exponential fit of ``omega_y(u)``, if made.
    force_models
        The model's normal-force density per ``t_w``, if computed.
    """

    block: dict[str, Any] = field(default_factory=dict)
    scores: list[model_runs.ModelScore] = field(default_factory=list)
    exp_fit: dict[str, Any] | None = None
    force_models: dict[int, Any] | None = None


def tau_vs_F(out: dict, contacts: DEMContacts) -> dict:
    """tau against 1/F, with the tau(t_w) of the run's aging analysis.

    ``out`` is the fit.json content so far (its ``tau`` block). With fewer than three
    measured tau at t_w > 0 the check raises the InputError that names the count.
    """
    tab = out.get("tau", {})
    if sum(1 for t in tab.get("t_w", []) if t > 0) >= 3:
        return model_compare.check_tau_tracks_inverse_F(tab["t_w"], tab["tau"],
                                                         tab["tau_err"], contacts.tw,
                                                         contacts.F)
    return model_compare.check_tau_tracks_inverse_F([], [], [], contacts.tw, contacts.F)


def compare(contacts: DEMContacts | None, out: dict, clock: str,
            fit_time_scale: bool) -> TrapComparison:
    """The trap model against the DEM: fits, prediction, hypothesis checks.

    Parameters
    ----------
    contacts
        The model inputs of the probing stage, ``None`` when the run was not analysed.
    out
        The fit.json content so far (for the tau ~ 1/F check).
    clock, fit_time_scale
        The model's clock and whether the taps per model time unit are fitted too.
    """
    res = TrapComparison()
    trap = res.block
    if contacts is None:
        trap["available"] = False
        trap.setdefault("dsigma_over_sigma0", None)
        return res
    for key, fn in (
        ("paper_fit", lambda: model_runs.fit_paper_model(
            contacts, clock=clock, fit_time_scale=fit_time_scale)),
        ("parameter_free", lambda: model_runs.predict_parameter_free(contacts, clock=clock)),
    ):
        try:
            s = fn()
        except (InputError, ConfigError) as exc:
            trap[key] = {"available": False, "message": str(exc)}
            continue
        res.scores.append(s)
        trap[key] = s.as_dict()
    hyp: dict = {}
    for key, fn in (
        ("omega_exponential", lambda: model_compare.check_exponential_yield(contacts)),
        ("tangential_uniform", lambda: model_compare.check_uniform_tangential(
            contacts.rej_ratio if contacts.rej_ratio is not None else [])),
        ("tau_tracks_inverse_F", lambda: tau_vs_F(out, contacts)),
    ):
        try:
            hyp[key] = fn()
        except (InputError, ConfigError) as exc:
            hyp[key] = {"available": False, "message": str(exc)}
    trap["hypotheses"] = hyp
    res.exp_fit = hyp.get("omega_exponential")
    if "paper_fit" in trap and "dsigma_over_sigma0" in trap["paper_fit"]:
        trap["dsigma_over_sigma0"] = trap["paper_fit"]["dsigma_over_sigma0"]
        trap["dsigma_over_sigma0_ci95"] = trap["paper_fit"]["dsigma_over_sigma0_ci95"]
        trap["first_tap"] = model_runs.first_tap_check(contacts, trap["dsigma_over_sigma0"],
                                                         clock)
        try:
            trap["model_exponents"] = model_runs.model_exponents(trap["dsigma_over_sigma0"],
                                                                 clock=clock)
        except (InputError, ConfigError) as exc:
            trap["model_exponents"] = {"available": False, "message": str(exc)}
        if contacts.force_counts is not None:
            try:
                fd = model_runs.force_distributions(contacts, trap["dsigma_over_sigma0"],
                                                    clock=clock)
            except (InputError, ConfigError) as exc:
                fd = {"available": False, "message": str(exc)}
            trap["force_distributions"] = fd
            if "t_w" in fd:
                res.force_models = {int(t): d for t, d in zip(fd["t_w"], fd["density"],
                                                              strict=True)}
    trap.setdefault("dsigma_over_sigma0", None)
    return res
