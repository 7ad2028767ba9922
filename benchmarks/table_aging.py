"""The per-pack table of an analysed and fitted aging replica set or sweep (docs/results.md).

    .venv/bin/python benchmarks/table_aging.py /work/runs/aging-window/set
    .venv/bin/python benchmarks/table_aging.py /work/runs/fig3-window [--markdown]

Reads each member run of ``SET`` (``replica=K`` of a replica set, ``LABEL`` of a sweep;
``summary.json`` after ``taplab analyze``, ``fit.json`` after ``taplab fit``) and prints,
per pack: phi_s by the fit's gauge, by the top surface and by the centre of mass, the yield
fraction F of the gentle taps binned in t_w (the gentle taps before the tap: 0, 1-9, 10-99,
100-), the same for F(> 1 nm), the slope
dF/d ln t_w (least squares over the taps with t_w >= 1), the control's F_null, how many
control null taps and gentle taps the relaxation cap ended with the pile still moving, the packing
change over the gentle and the reset taps, alpha, beta (over all t_w, and in ``--markdown``
also within each decade of t_w, and without the tau beyond their t_w's longest lag)
and x with their 95 % intervals, the
trap model's own beta at that x, the exponent gamma of tau ~ F^-gamma, tau at the first
and last fitted t_w, and the verdict of fit.json's controls. ``--markdown`` prints one
table row per pack instead (the columns of docs/results.md). Nothing is run.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

import numpy as np
from taplab.analysis.pipeline.numtext import interval
from taplab.workflow.rundata import RunData

BINS = ((0, 0), (1, 9), (10, 99), (100, None))


def pack_row(run: Path) -> dict:
    """The numbers of one analysed and fitted replica."""
    with RunData(run) as data:  # summary.json, with quiet filled in for an older one
        summary = data.summary
    fit = json.loads((run / "fit.json").read_text())
    taps = summary["taps"]
    gentle = [t for t in taps if t["stage"] == "gentle"]
    tw = np.arange(len(gentle))
    f = np.array([np.nan if t.get("sliding_fraction") is None else t["sliding_fraction"]
                  for t in gentle])
    f1 = np.array([(t.get("sliding_fraction_by_slip_m") or {}).get("1e-09", np.nan)
                   for t in gentle], float)
    ok = np.isfinite(f) & (tw >= 1)
    slope = float(np.polyfit(np.log(tw[ok]), f[ok], 1)[0])
    nulls = [t for t in taps if t["stage"] == "null"]
    # the control: the last null stage before the probe (the rests before it wait out creep)
    before = [t for t in nulls if t["index"] < gentle[0]["index"]]
    control = [t for t in before if t.get("stage_index") == before[-1].get("stage_index")]
    resets = [t for t in taps if t["stage"] == "reset"]
    trap = fit["trap_model"]
    gamma = trap.get("hypotheses", {}).get("tau_tracks_inverse_F", {})
    start = phi_start(summary, fit, gentle[0]["index"])
    return {
        "phi_s": fit["phi_s"],
        # the same start by the camera's gauge and by the centre of mass (a bulk box of a few
        # dozen bead volumes on a small window is the noisiest of the three)
        "phi_s_surface": start.get("phi_surface"), "phi_s_com": start.get("phi_com"),
        "F": [_bin(f, tw, b) for b in BINS], "F_1nm": [_bin(f1, tw, b) for b in BINS],
        "dF_dlntw": slope, "F_null": nulls[-1]["sliding_fraction"],
        # taps the relaxation cap ended with the pile moving: a pack not at rest
        "not_quiet_null_gentle": (_not_quiet(control), _not_quiet(gentle)),
        "dphi_gentle": gentle[-1]["phi_com"] - nulls[-1]["phi_com"],
        "dphi_reset": resets[-1]["phi_com"] - gentle[-1]["phi_com"] if resets else None,
        # a value the fit could not measure is None (fit.json's messages say why)
        "alpha": (fit["alpha"].get("value"), fit["alpha"].get("ci95")),
        "beta": (fit["beta"].get("value"), fit["beta"].get("ci95")),
        # the same within each decade of t_w (absent in fits before it was written)
        "beta_by_decade": [(b["value"], b["ci95"]) for b in fit.get("beta_by_decade", [])],
        # without the tau beyond their t_w's longest lag, and how many those are
        "beta_within_lags": ((fit.get("beta_within_lags") or {}).get("value"),
                             (fit.get("beta_within_lags") or {}).get("ci95")),
        "tau_beyond_lags": len((fit.get("beta_within_lags") or {}).get("t_w_left_out", [])),
        "x": (trap.get("dsigma_over_sigma0"), trap.get("dsigma_over_sigma0_ci95")),
        "model_beta": (trap.get("model_exponents", {}).get("beta"),
                       trap.get("model_exponents", {}).get("beta_ci95")),
        "gamma": (gamma.get("gamma"), gamma.get("gamma_ci95")),
        "tau_first_last": _tau_ends(fit["tau"]),
        "particle_steps": summary["n_particles"] * sum(t["steps"] for t in taps),
        "controls": _controls(fit.get("controls")),
        "messages": fit.get("messages", []),
    }


def _controls(block: dict | None) -> str:
    """fit.json's verdict: ``pass``, ``fail: <the controls failed>`` or ``n/a``."""
    if not block or block.get("passed") is None:
        return "n/a"
    if block["passed"]:
        return "pass"
    failed = [name for name in ("null", "gentle", "overburden")
              if (block.get(name) or {}).get("passed") is False]
    return "fail: " + ", ".join(failed + (["at rest"] if block.get("at_rest") is False else []))


def _not_quiet(taps: list[dict]) -> int:
    """How many of ``taps`` ended with the pile still moving."""
    return sum(t.get("quiet") is False for t in taps)


def phi_start(summary: dict, fit: dict | None, index: int) -> dict:
    """phi_bulk, phi_surface and phi_com of the rest state before tap ``index``.

    From fit.json's ``phi_s_by_gauge`` when it has it, else from summary.json: the record of
    tap ``index - 1``, or the prepared pack's (``initial``) when the stage starts at tap 1.
    """
    if fit and fit.get("phi_s_by_gauge"):
        return fit["phi_s_by_gauge"]
    if index <= 1:
        return summary.get("initial") or {}
    return next((t for t in summary["taps"] if t["index"] == index - 1), {})


def _tau_ends(tau: dict) -> tuple | None:
    """(t_w, tau) at the first and the last t_w where tau was fitted."""
    tw, values = tau.get("t_w") or [], tau.get("tau") or []
    return ((tw[0], values[0]), (tw[-1], values[-1])) if tw else None


def members(root: Path) -> list[Path]:
    """The member runs under ``root``: its replicas, its sweep's labels, or both nested."""
    found = [p.parent for p in root.glob("*/summary.json")]
    found += [p.parent for p in root.glob("*/replica=*/summary.json")]
    return sorted(found, key=_natural)


def _natural(path: Path) -> list:
    """Sort key reading the numbers of a path as numbers: taps=20 before taps=120."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(path))]


def _bin(values: np.ndarray, tw: np.ndarray, b: tuple[int, int | None]) -> float:
    lo, hi = b
    sel = (tw >= lo) & (tw <= (hi if hi is not None else tw.max())) & np.isfinite(values)
    return float(np.mean(values[sel])) if sel.any() else float("nan")


def _num(v, digits: int = 3, signed: bool = False) -> str:
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return "n/a"
    return f"{v:+.1e}" if signed else f"{v:.{digits}f}"


def _ci(pair) -> str:
    return interval(*pair)


#: The columns of ``--markdown``: header, and the cell of a row.
MARKDOWN = (
    ("member", lambda name, r: name),
    ("φ_s bulk / surface / com", lambda name, r: " / ".join(
        _num(r[k]) for k in ("phi_s", "phi_s_surface", "phi_s_com"))),
    ("Δφ_com gentle", lambda name, r: _num(r["dphi_gentle"], signed=True)),
    ("F by t_w bin", lambda name, r: " → ".join(_num(f, 2) for f in r["F"])),
    ("F_null", lambda name, r: _num(r["F_null"])),
    ("not at rest: control / gentle taps", lambda name, r: " / ".join(
        str(n) for n in r["not_quiet_null_gentle"])),
    ("β [95 %]", lambda name, r: _ci(r["beta"])),
    ("β by decade of t_w (1–10, 10–100, ...)", lambda name, r: "; ".join(
        _ci(b) for b in r["beta_by_decade"]) or "n/a"),
    ("β, τ within lags (τ left out)", lambda name, r: f"{_ci(r['beta_within_lags'])} "
                                                       f"({r['tau_beyond_lags']})"),
    ("α [95 %]", lambda name, r: _ci(r["alpha"])),
    ("x [95 %]", lambda name, r: _ci(r["x"])),
    ("controls", lambda name, r: r["controls"]),
    ("particle-steps", lambda name, r: f"{r['particle_steps']:.2e}"),
)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    markdown = "--markdown" in args
    paths = [a for a in args if a != "--markdown"]
    if len(paths) != 1:
        print("usage: table_aging.py SET [--markdown]", file=sys.stderr)
        return 2
    root = Path(paths[0])
    if markdown:
        print("| " + " | ".join(h for h, _ in MARKDOWN) + " |")
        print("|" + "---|" * len(MARKDOWN))
    for run in members(root):
        name = str(run.relative_to(root))
        if not (run / "fit.json").is_file():
            print(f"| {name} | not fitted yet |" if markdown else
                  f"{name}\n  not fitted yet: taplab analyze, then taplab fit")
            continue
        row = pack_row(run)
        messages = row.pop("messages")
        if markdown:
            print("| " + " | ".join(cell(name, row) for _, cell in MARKDOWN) + " |")
            continue
        print(name)
        for message in messages:
            print(f"  note: {message}")
        for key, value in row.items():
            print(f"  {key:15s} {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
