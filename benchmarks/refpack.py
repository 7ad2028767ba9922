"""The reference pack shared by the stiffness reference and the cost-error map.

One protocol, one pack per seed: a 6 x 6 x 6-diameter window (about 240 beads) with the
shipped scene (smooth drive, Janssen overburden), compacted by strong taps at 10 MPa, left to
stop creeping (null taps), then probed at the modulus or with the knob under test:

    prepare, compact (300 nm, to phi_surface 0.56 or 20 taps), SETTLE_TAPS null taps,
    2 null taps (the control; the first re-settles after a modulus change), GENTLE gentle taps

Every configuration of a pack probes the same compacted state: the stages before the probe
are computed once (the stage cache, ``inject_prefix`` for a knob that changes the scene), so a
knob's effect is a paired difference on the same pack, and the pack-to-pack scatter comes
from several seeds. ``observe`` reads one analysed run into the numbers both benchmarks report.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

SEEDS = (15485863, 32452843, 49979687, 67867967, 86028121)
SETTLE_TAPS = 6
GENTLE = 6
#: Stages of the shared prefix: prepare, compact, settle.
PREFIX = 3


def protocol_doc(window: float, modulus: float | None, gentle: int, seed: int,
                 scene: dict | None = None, gentle_amplitude: float = 50e-9) -> dict:
    """The reference protocol at one modulus (``None``: the scene's own, 10 MPa).

    ``scene`` entries are merged into the scene tables (a knob); ``gentle_amplitude`` is the
    probe's amplitude (scaled with the frequency at fixed peak acceleration).
    """
    stiff = {} if modulus is None else {"youngs_modulus_pa": modulus}
    base: dict[str, Any] = {"cell": {"window_x_diameters": window, "window_y_diameters": window,
                                     "fill_height_diameters": window},
                            "vibration": {"cycles": 4},
                            "relaxation": {"quiet_ratio": 1e-8, "max_s": 5e-3}}
    for table, values in (scene or {}).items():
        base[table] = {**base.get(table, {}), **values}
    return {
        "name": "stiffness-reference",
        "scene": base,
        "stages": [{"kind": "prepare", "seed": seed},
                   {"kind": "compact", "amplitude_m": 300e-9, "taps": 20, "target_phi": 0.56,
                    "check_every": 5, "keep_contacts": "none"},
                   # under the overburden a freshly compacted pack creeps for ~40 ms (its
                   # kinetic energy stays ~300x above quiet): let it settle at the soft
                   # modulus, where waiting is cheap, before any measurement
                   {"kind": "null", "taps": SETTLE_TAPS, "keep_contacts": "none"},
                   {"kind": "null", "taps": 2, "keep_particles": "all",
                    "keep_contacts": "all", **stiff},
                   {"kind": "gentle", "amplitude_m": gentle_amplitude, "taps": gentle,
                    "keep_particles": "all", "keep_contacts": "all", **stiff}],
    }


def inject_prefix(cache: Path, base_run: Path, proto) -> None:
    """File the base run's first PREFIX stages under ``proto``'s stage keys in the cache.

    A knob that changes the scene changes every stage key; this makes its run start its
    probe from the very pack the base configuration probed.
    """
    from taplab.workflow import stagecache

    for i in range(PREFIX):
        st = proto.stages[i]
        stagecache.store(cache, proto.stage_hash(i), base_run / "stages" / f"{i:02d}-{st.kind}")


def is_complete(run: Path) -> bool:
    """Whether ``run`` is a finished run directory (its summary says so)."""
    summary = run / "summary.json"
    return summary.is_file() and json.loads(summary.read_text()).get("status") == "complete"


def sem(x: Any) -> float:
    """Standard error of the mean (NaN for fewer than two values)."""
    x = np.asarray([v for v in x if v is not None and np.isfinite(v)], float)
    return float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")


def observe(root: Path, reanalyse: bool = False) -> dict[str, Any]:
    """The numbers of one run of the reference protocol (``taplab analyze`` first if needed).

    F and its absolute-slip fractions are means over the gentle taps after the first
    (the first follows the stiffer null stage's re-settle in a few runs); the median
    non-affine displacement per gentle tap uses the rigid-and-affine removal of the DWS
    analysis; particle-steps count the probe (null and gentle) taps.
    """
    from taplab.analysis.dws import relative_displacements
    from taplab.analysis.pipeline.analyze import analyze_run
    from taplab.workflow.rundata import RunData

    run = RunData(root)
    taps = run.summary.get("taps", [])
    probe = [t for t in taps if t.get("stage_index", 0) >= PREFIX]
    if reanalyse or not any("sliding_fraction_by_slip_m" in t for t in probe):
        analyze_run(root, figures=False)
        run = RunData(root)
        taps = run.summary["taps"]
        probe = [t for t in taps if t.get("stage_index", 0) >= PREFIX]
    gentle = [t for t in probe if t["stage"] == "gentle"]
    null = [t for t in probe if t["stage"] == "null" and t.get("sliding_fraction") is not None]
    use = gentle[1:]
    n = run.summary["n_particles"]
    lx = run.window_size()[0]
    dr_med, fn_pool = [], []
    with run:
        prev = run.state(gentle[0]["index"] - 1)
        for t in gentle:
            cur = run.state(t["index"])
            ia = np.argsort(prev.read("particles/id"))
            ib = np.argsort(cur.read("particles/id"))
            dr, _ = relative_displacements(prev.read("particles/position")[ia],
                                           cur.read("particles/position")[ib], period=lx)
            dr_med.append(float(np.median(np.linalg.norm(dr, axis=1))))
            fn = np.linalg.norm(cur.read("pairs/force_normal"), axis=1)
            fn_pool.append(fn / fn.mean())
            prev = cur
    keys = ("1e-10", "1e-09", "1e-08")
    F = [t["sliding_fraction"] for t in use]
    seg_time = _probe_liggghts_time(root)
    steps = sum(t["steps"] for t in probe)
    return {
        "n_particles": n, "n_taps": len(use), "F": float(np.mean(F)), "F_sem_taps": sem(F),
        "F_per_tap": [t["sliding_fraction"] for t in gentle],
        # the control is the null tap just before the gentle ones: the first null tap after
        # a change of scene or modulus measures the change (an unloading, a re-settle)
        "F_null": float(null[-1]["sliding_fraction"]) if null else None,
        "F_null_first": float(null[0]["sliding_fraction"]) if null else None,
        "sliding_fraction_by_slip_m": {
            k: float(np.mean([t["sliding_fraction_by_slip_m"][k] for t in use])) for k in keys},
        "median_nonaffine_displacement_m": float(np.median(dr_med[1:])),
        "nonaffine_per_tap_m": dr_med,
        "dphi_com_gentle": float(gentle[-1]["phi_com"] - _last_null(probe)["phi_com"]),
        "phi_com_after_compaction": _phi_after_compaction(taps),
        "taps_at_relaxation_cap": int(sum(1 for t in probe if t["kinetic_energy_J"] >
                                          _quiet_threshold(run))),
        "particle_steps": int(n * steps), "steps_per_gentle_tap": float(
            np.mean([t["steps"] for t in gentle])),
        "liggghts_time_s": seg_time, "timestep_s": _probe_dt(run),
        "fn_over_mean": np.concatenate(fn_pool[1:]),
    }


def _last_null(probe: list[dict]) -> dict:
    return [t for t in probe if t["stage"] == "null"][-1]


def _phi_after_compaction(taps: list[dict]) -> float | None:
    comp = [t for t in taps if t["stage"] == "compact"]
    return comp[-1]["phi_com"] if comp else None


def _quiet_threshold(run) -> float:
    rel = run.params["scene"]["relaxation"]
    e = run.params["scene"]["derived"]["energy_scale_j"]
    return float(rel["quiet_ratio"]) * float(e) * run.summary["n_particles"]


def _probe_dt(run) -> float:
    st = run.params["stages"][-1]
    return float(st.get("timestep_s", run.summary["timestep_s"]))


def _probe_liggghts_time(root: Path) -> float:
    """LIGGGHTS seconds of the probe stages (their segments' records)."""
    import json

    total = 0.0
    for sdir in sorted((Path(root) / "stages").iterdir()):
        if int(sdir.name.split("-")[0]) < PREFIX:
            continue
        for rec in sdir.glob("seg*/record.json"):
            total += json.loads(rec.read_text())["liggghts_s"]
    return total


def bare_deck(segment_deck: str, steps: int) -> str:
    """The physics of a taplab segment deck without taplab: system, materials, walls at
    rest, gravity, drag and the integrator, then ``run steps``.

    Cut before the monitors: no moving mesh, comoving-fluid variables, overburden, kinetic-
    energy checks or dumps. Timing it against the taplab deck on the same restart and steps
    is the cost of what taplab adds to LIGGGHTS.
    """
    head = segment_deck.split("# ---- monitors", 1)[0]
    return head + f"run {int(steps)}\n"


def one_tap_deck(segment_deck: str) -> str:
    """A taplab segment deck cut to its first tap (the same restart, drive and checks)."""
    import re

    return re.sub(r"^variable tap loop (\d+) \d+$", r"variable tap loop \1 \1", segment_deck,
                  count=1, flags=re.M)


def time_decks(segment: Path, decks: dict[str, str], repeats: int = 2) -> dict[str, float]:
    """Best LIGGGHTS seconds of each deck, run from the segment's restart, interleaved.

    Each deck runs in a scratch copy of the segment's run directory (its states and dumps left
    out); the machine is shared: the interleaving shares its drift between the decks.
    """
    import shutil
    import subprocess
    import tempfile
    import time

    best = dict.fromkeys(decks, math.inf)
    with tempfile.TemporaryDirectory(prefix="taplab-timing-") as tmp:
        work = Path(tmp) / segment.parent.name / segment.name
        shutil.copytree(segment.parent.parent, Path(tmp), dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns("states.h5", "dumps", "*.dump"))
        (work / "dumps").mkdir(exist_ok=True)
        for _ in range(repeats):
            for key, deck in decks.items():
                (work / "t.in").write_text(deck)
                t0 = time.perf_counter()
                subprocess.run(["liggghts", "-in", "t.in", "-log", f"{key}.log", "-screen",
                                "/dev/null"], cwd=work, check=True, stdin=subprocess.DEVNULL)
                best[key] = min(best[key], time.perf_counter() - t0)
    return best


def time_against_bare(segment: Path, steps: int, repeats: int = 2) -> dict[str, float]:
    """LIGGGHTS seconds of one taplab tap and of the bare deck of the same steps, interleaved
    (best of ``repeats`` each, :func:`time_decks`)."""
    text = (segment / "deck.in").read_text()
    best = time_decks(segment, {"taplab_s": one_tap_deck(text),
                                "bare_s": bare_deck(text, steps)}, repeats)
    best["ratio"] = best["taplab_s"] / best["bare_s"]
    best["steps"] = steps
    return best
