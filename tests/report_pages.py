"""Run directories shaped like real ones, for the report's tests (tests/test_report*.py).

On top of the synthetic run of tests/test_render.py (a lattice with contacts, no physics),
:func:`dress_run` writes what the pipeline writes there: ``params.json`` with its derived
copies and canonical inputs, ``summary.json`` with a per-tap table (compaction, gentle, null
and reset taps; yield fractions per slip threshold), ``fit.json`` with every block the
headline reads, and figures of the sizes the analyses draw.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from taplab.workflow import store
from test_render import make_synthetic_run

D = 45e-6
SLIPS = ("1e-10", "1e-09", "1e-08")

#: Figures the analyses write, with the pixel sizes they have (110-130 dpi matplotlib).
FIGURES = {
    "fit_compaction.png": (668, 485), "fit_g_tw.png": (649, 513), "fit_tau_tw.png": (681, 485),
    "fit_trap_model.png": (636, 506), "contacts_yield_fraction.png": (660, 462),
    "contacts_force_distribution.png": (1100, 462), "contacts_network.png": (1100, 440),
    "contacts_joint.png": (605, 495), "misc.png": (300, 200),
}


def png(path: Path, size: tuple[int, int] = (12, 8), value: int = 128) -> bytes:
    """A PNG of ``size`` (width, height) with a gradient, standing in for a figure."""
    from PIL import Image

    w, h = size
    grad = (np.arange(w)[None, :] * 255 // max(w - 1, 1) + value) % 256
    img = np.repeat(np.repeat(grad[:, :, None], 3, axis=2), h, axis=0).astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(img).save(path)
    return path.read_bytes()


def stages() -> list[dict[str, Any]]:
    """The stages of params.json: prepare, 5 strong, 20 gentle, 5 null, 2 reset, 2 gentle."""
    strong = {"amplitude_m": 3e-7, "gamma": 1.54, "keep_particles": "all",
              "keep_contacts": "none", "restart_every": 25, "timestep_s": 2.6e-7,
              "steps_per_period": 3799, "youngs_modulus_used_pa": 1e7}
    return [{"kind": "prepare", "seed": 15485863, "insert_phi": 0.3},
            {"kind": "compact", "taps": 5, **strong},
            {"kind": "gentle", "taps": 20, **strong, "amplitude_m": 5e-8, "gamma": 0.26},
            {"kind": "null", "taps": 5, **strong, "amplitude_m": 0.0, "gamma": 0.0},
            {"kind": "reset", "taps": 2, **strong},
            {"kind": "gentle", "taps": 2, **strong, "amplitude_m": 5e-8, "gamma": 0.26}]


def taps() -> list[dict[str, Any]]:
    """summary.json's per-tap table for :func:`stages`: F decays as 1/t_w in the gentle taps."""
    out, n = [], 0
    for st in stages()[1:]:
        for k in range(st["taps"]):
            n += 1
            f = {"compact": 0.9, "reset": 0.95, "null": 2e-4,
                 "gentle": 0.05 / (1 + k) if n < 30 else 0.06}[st["kind"]]
            out.append({"index": n, "stage": st["kind"], "stage_index": stages().index(st),
                        "amplitude_m": st["amplitude_m"], "gamma": st["gamma"],
                        "steps": 37998, "kinetic_energy_J": 3e-17, "wall_load_N": 4.8e-6,
                        "phi_surface": 0.55, "phi_bulk": 0.60 + 0.002 * min(n, 5) + 1e-5 * n,
                        "phi_com": 0.53, "sliding_fraction": f,
                        "sliding_fraction_by_slip_m": {s: f / (1 + i) for i, s in
                                                       enumerate(SLIPS)},
                        "kept_particles": True, "kept_contacts": st["kind"] == "gentle",
                        "n_contacts_before": 334, "yielded_fraction": f})
    return out


def params(n_particles: int) -> dict[str, Any]:
    """params.json: the resolved scene with its ``derived`` copies, stages and inputs."""
    derived = {"timestep_s": 2.632e-7, "steps_per_period": 3799, "lid_pressure_pa": 93.66}
    scene = {"beads": {"diameter_m": D, "diameter_std_m": 2e-6, "youngs_modulus_pa": 1e7,
                       "youngs_modulus_real_pa": 6.3e10, "poisson_ratio": 0.25,
                       "friction": 0.5, "class_diameters_m": [4.1e-5, 4.3e-5, 4.5e-5]},
             "fluid": {"kind": "water", "viscosity_pa_s": 1e-3},
             "cell": {"window_x_m": 8 * D, "window_y_m": 8 * D, "fill_height_m": 16 * D,
                      "n_particles_used": n_particles, "walls": ["bottom", "y_lo", "y_hi"]},
             "vibration": {"waveform": "square", "frequency_hz": 1000.0, "cycles": 3,
                           "harmonics": 1, "envelope": "ramps"},
             **derived, "derived": dict(derived)}
    inputs_scene = {"beads": {k: scene["beads"][k] for k in ("diameter_m", "friction")},
                    "cell": {"real_height_m": 0.03, "window_x_diameters": 8.0}}
    st = stages()
    return {"name": "report-test", "description": "A run shaped like make demo's, for the "
            "report's tests.", "run_hash": "0123456789abcdef", "scene": scene, "stages": st,
            "inputs": {"scene": inputs_scene,
                       "stages": [{k: s[k] for k in ("kind",)} for s in st]}}


def fit() -> dict[str, Any]:
    """fit.json with every block the headline reads (values of a real fit of a test run)."""
    return {
        "run": "RUN", "stage": "gentle", "method": "gaussian", "n_rest_states": 21,
        "phi_s": 0.6179,
        "alpha": {"value": 0.4394, "err": 0.021, "ci95": [0.373, 0.506], "n": 4},
        "beta": {"value": 1.0317, "err": 0.081, "ci95": [0.685, 1.378], "n": 4},
        "tau": {"t_w": [1, 2, 4, 8, 16], "tau": [2.0, 4.5, 10.5, 18.7, 40.0],
                "tau_err": [0.4, 0.7, 1.3, 1.0, 5.0],
                "tau_ci95": [[1.1, 3.6], [2.7, 7.5], [6.1, 17.9], [9.4, 37.0], [20.0, 60.0]],
                "alpha": [0.39, 0.41, 0.47, 0.47, 0.5], "max_lag": [19, 18, 16, 12, 4],
                "unsuccessful": {"0": "g is below 0.05 from the first lag: tau < 1"}},
        "trap_model": {
            "paper_fit": {"dsigma_over_sigma0": 0.0061,
                          "dsigma_over_sigma0_ci95": [0.0049, 0.0075]},
            "dsigma_over_sigma0": 0.0061, "dsigma_over_sigma0_ci95": [0.0049, 0.0075],
            "first_tap": {"F_first_model": 0.0311, "F_first_dem": 0.0083},
            "model_exponents": {"x": 0.0061, "t_w": [10.0, 100.0, 1000.0],
                                "tau": [5.68e5, 4.69e6, 5.13e7], "alpha": [0.36, 0.38, 0.38],
                                "beta": 1.013, "beta_ci95": [0.975, 1.05],
                                "alpha_mean": 0.377, "alpha_range": [0.355, 0.3845]}},
        "messages": ["number of contacts unknown: F errors assume 1000 contacts per tap"],
        "figures": ["figures/fit_g_tw.png"],
    }


def dress_run(root: Path, with_fit: bool = True, figures: dict[str, tuple[int, int]] | None
              = None) -> Path:
    """A synthetic run (tests/test_render.py) dressed as the pipeline leaves a real one."""
    make_synthetic_run(root, slid_mask=True)
    n = store.read_json(root / "summary.json")["n_particles"]
    store.write_json_atomic(root / "params.json", params(n))
    store.write_json_atomic(root / "summary.json", {
        "protocol": "report-test", "status": "complete", "n_particles": n,
        "initial": {"phi_bulk": 0.598}, "taps": taps(),
        "contacts": {"sigma0_N": 1.67e-7, "per_amplitude": {"5e-08": {"mean_F": 0.01}}}})
    if with_fit:
        store.write_json_atomic(root / "fit.json", fit())
    for name, size in (FIGURES if figures is None else figures).items():
        png(root / "figures" / name, size)
    return root
