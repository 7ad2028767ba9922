"""Render LIGGGHTS input decks from the jinja2 templates in ``taplab.inputs/templates``.

A deck is plain text, readable and diffable: every number in it is written out, nothing is read
from the environment. Undefined template variables are errors (``StrictUndefined``), so a
misspelt placeholder cannot pass silently.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import jinja2
from taplab.workflow import overburden
from taplab.workflow.dumps import PAIR_KEYWORDS, WALL_KEYWORDS
from taplab.workflow.protocol import (
    Prepare,
    Protocol,
    TapStage,
    stage_modulus,
    stage_scene,
    stage_timestep,
)
from taplab.workflow.scene import Scene

#: LIGGGHTS 3.8 in SI units accepts Young's moduli up to 1 GPa unless ``hard_particles yes``.
HARD_PARTICLES_ABOVE_PA = 1e9

_PAIR_WIDTHS = {"pos": 6, "id": 3, "force": 3, "force_normal": 3, "force_tangential": 3,
                "history": 3, "delta": 1}
_FMT = {"pos": "%.12g", "id": "%.0f", "force": "%.9g", "force_normal": "%.9g",
        "force_tangential": "%.9g", "history": "%.9g", "delta": "%.9g"}
PARTICLE_COLUMNS = ("id", "type", "x", "y", "z", "radius", "vx", "vy", "vz")
_PARTICLE_FORMAT = "%d %d %.12g %.12g %.12g %.10g %.8g %.8g %.8g"
DUMP_DIR = "dumps"


def _g(x: float) -> str:
    return f"{float(x):.15g}"


def environment() -> jinja2.Environment:
    """The jinja2 environment over the shipped templates."""
    root = resources.files("taplab.inputs") / "templates"
    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(root)),
                             undefined=jinja2.StrictUndefined, keep_trailing_newline=True,
                             trim_blocks=True, lstrip_blocks=True, autoescape=False)
    env.filters["g"] = _g
    return env


def is_prime(n: int) -> bool:
    if n < 2:
        return False
    return all(n % p for p in range(2, math.isqrt(n) + 1))


def next_prime(n: int) -> int:
    """Smallest prime >= n (LIGGGHTS wants prime seeds > 10000)."""
    n = max(n, 10007)
    while not is_prime(n):
        n += 1
    return n


def _columns(keywords: tuple[str, ...], compute: str) -> tuple[str, str]:
    cols, fmts = [], []
    i = 1
    for kw in keywords:
        for _ in range(_PAIR_WIDTHS[kw]):
            cols.append(f"c_{compute}[{i}]")
            fmts.append(_FMT[kw])
            i += 1
    return " ".join(cols), " ".join(fmts)


@dataclass(frozen=True)
class Geometry:
    """Box and insertion region of a protocol's window (m)."""

    box: tuple[float, ...]
    insert_region: tuple[float, ...]
    wall_height: float


def geometry(scene: Scene, insert_phi: float) -> Geometry:
    """Simulation box and insertion region for inserting the beads at ``insert_phi``."""
    b = scene.beads
    d, w = b.classes()
    r_max = 0.5 * float(d.max())
    lx, ly = scene.cell.window(b)
    n = scene.cell.count(b)
    mean_vol = float((w * math.pi / 6.0 * d**3).sum())
    margin = 0.5 * b.diameter_m
    ins_x = (0.0, lx) if scene.cell.periodic_x else (r_max, lx - r_max)
    ins_y = (0.0, ly) if scene.cell.periodic_y else (r_max, ly - r_max)
    area = (ins_x[1] - ins_x[0]) * (ins_y[1] - ins_y[0])
    h_ins = n * mean_vol / (area * insert_phi)
    z_lo_ins = r_max
    z_hi_ins = z_lo_ins + h_ins + 2 * r_max
    z_top = z_hi_ins + 2.0 * b.diameter_m
    box_x = (0.0, lx) if scene.cell.periodic_x else (-margin, lx + margin)
    box_y = (0.0, ly) if scene.cell.periodic_y else (-margin, ly + margin)
    return Geometry(box=(*box_x, *box_y, -margin, z_top),
                    insert_region=(*ins_x, *ins_y, z_lo_ins, z_hi_ins),
                    wall_height=z_top - 0.25 * b.diameter_m)


def kinetic_scale(proto: Protocol, stage_index: int) -> float:
    """Per-bead kinetic energy (J) a healthy stage may reach: the blow-up unit.

    The larger of m g' d and, for a tap stage, the kinetic energy of a bead moving at the
    cell's peak speed; for the preparation, the free fall from the top of the insertion region.
    """
    scene = stage_scene(proto, stage_index)
    m = scene.beads.mass_kg
    st = proto.stages[stage_index]
    base = scene.energy_scale()
    if isinstance(st, TapStage):
        return max(base, 0.5 * m * scene.vibration.peak_speed(st.amplitude_m) ** 2)
    g = geometry(scene, proto.stages[0].insert_phi)
    return max(base, m * scene.gravity * g.insert_region[5])


def _common(proto: Protocol, stage_index: int, np_ranks: int, contacts: bool) -> dict[str, Any]:
    scene = stage_scene(proto, stage_index)
    b, f = scene.beads, scene.fluid
    d, _w = b.classes()
    nt = len(d) + 1
    modulus = stage_modulus(proto, stage_index)
    dt, nper = stage_timestep(proto, stage_index)
    n = scene.cell.count(b)
    rel = scene.relaxation
    check_steps = max(1, round(rel.check_interval_s / dt))
    drag0 = f.drag_coefficient(b.diameter_m)
    pair_cols, pair_fmt = _columns(PAIR_KEYWORDS, "pgl")
    wall_cols, wall_fmt = _columns(WALL_KEYWORDS, "wgl")
    procs = None
    if np_ranks > 1:
        # The box is as tall as the insertion region (beads poured at insert_phi ~ 0.3), about
        # twice the settled pile, and LIGGGHTS cuts it into equal slabs: a z split leaves the
        # upper ranks empty (np=2 '1 1 *': 1.07x, '2 1 1': 1.72x, bench_mpi.py). LIGGGHTS 3.8
        # has no 'balance', and change_box is refused after read_restart, so split x and y only.
        procs = "* * 1" if scene.numerics.processors == "auto" else scene.numerics.processors
    prep = proto.stages[0]
    wx, wy = scene.cell.window(b)[:2]
    lid = scene.lid_pressure() * wx * wy
    particle_cols = PARTICLE_COLUMNS + ((overburden.LOADED_COLUMN,) if lid else ())
    return {
        "stage_key": proto.stage_hash(stage_index), "stage_index": stage_index,
        "boundary": " ".join(["p" if scene.cell.periodic_x else "f",
                              "p" if scene.cell.periodic_y else "f", "f"]),
        "processors": procs,
        "box": [_g(v) for v in geometry(scene, prep.insert_phi).box],
        "n_types": nt, "skin": scene.numerics.skin_diameters * b.diameter_m, "dt": dt,
        "youngs": [_g(modulus)] * nt, "poisson": [_g(b.poisson_ratio)] * nt,
        # LIGGGHTS' SI check refuses E > 1 GPa unless told the particles are hard
        "hard_particles": modulus > HARD_PARTICLES_ABOVE_PA,
        "restitution": [_g(b.restitution)] * nt * nt, "friction": [_g(b.friction)] * nt * nt,
        "rolling": [_g(b.rolling_friction)] * nt * nt if b.rolling_friction > 0 else None,
        "mesh_file": "cell.stl", "gravity": scene.gravity, "drag": drag0,
        "drag_scales": [(i + 1, float(di / b.diameter_m)) for i, di in enumerate(d)],
        "thermo_every": 1_000_000_000, "contacts": contacts,
        "quiet": scene.quiet_energy(),
        "blowup": rel.blowup_ratio * kinetic_scale(proto, stage_index) * n,
        "check_steps": check_steps,
        "min_checks": max(1, math.ceil(rel.min_s / (check_steps * dt) - 1e-9)),
        "max_checks": max(1, math.ceil(rel.max_s / (check_steps * dt) - 1e-9)),
        "dump_dir": DUMP_DIR, "pair_columns": pair_cols, "pair_format": pair_fmt,
        "wall_columns": wall_cols, "wall_format": wall_fmt,
        "particle_columns": " ".join(particle_cols),
        "particle_format": _PARTICLE_FORMAT + (" %.0f" if lid else ""),
        "pair_keywords": " ".join(PAIR_KEYWORDS), "wall_keywords": " ".join(WALL_KEYWORDS),
        "steps_per_period": nper,
        "n_particles": n, "restart_out": "end.restart",
        "lid_force": lid,
        "lid_layer": scene.cell.lid_layer_diameters * b.diameter_m,
    }


def render_prepare(proto: Protocol, np_ranks: int = 1) -> str:
    """Deck of the first stage: insertion and sedimentation."""
    st = proto.stages[0]
    assert isinstance(st, Prepare)
    scene = proto.scene
    ctx = _common(proto, 0, np_ranks, contacts=True)
    d, w = scene.beads.classes()
    classes = [{"seed": next_prime(st.seed + 7919 * (i + 1)), "radius": 0.5 * float(di),
                "weight": float(wi)} for i, (di, wi) in enumerate(zip(d, w, strict=True))]
    dt = ctx["dt"]
    ctx.update({
        "restart_in": None, "classes": classes, "density": scene.beads.density_kg_m3,
        "seeds": {"distribution": next_prime(st.seed + 104729), "insert": next_prime(st.seed)},
        "insert_region": [_g(v) for v in geometry(scene, st.insert_phi).insert_region],
        "insert_phi": st.insert_phi, "drag_scale": st.drag_scale,
        "settle_checks": max(1, math.ceil(st.settle_max_s / (ctx["check_steps"] * dt))),
    })
    return environment().get_template("prepare.in.j2").render(**ctx)


def _condition(taps: list[int], first: int, last: int) -> str:
    inside = [t for t in taps if first <= t <= last]
    if not inside:
        return ""
    if inside == list(range(first, last + 1)):
        return "1 == 1"
    return " || ".join(f"${{tap}} == {t}" for t in inside)


def render_taps(proto: Protocol, stage_index: int, first_tap: int, last_tap: int,
                restart_in: str, keep_particles: list[int], keep_contacts: list[int],
                np_ranks: int = 1, first_segment: bool = True) -> str:
    """Deck of one segment of a tap stage: global taps ``first_tap..last_tap``.

    Parameters
    ----------
    proto
        The protocol.
    stage_index
        Index of the tap stage in ``proto.stages``.
    first_tap, last_tap
        Global tap numbers (1 = the protocol's first tap) of this segment.
    restart_in
        Restart file to start from, relative to the segment directory.
    keep_particles, keep_contacts
        Global tap numbers whose rest state is dumped.
    np_ranks
        MPI ranks the deck will run on (sets the ``processors`` grid).
    first_segment
        The segment starts the stage: if the stage's modulus differs from the previous
        stage's, the pack re-settles before the first tap (a pack settled at one stiffness is
        not at rest at another: its overlaps are (E_old / E_new)^(2/3) times too large).
    """
    st = proto.stages[stage_index]
    assert isinstance(st, TapStage)
    scene = stage_scene(proto, stage_index)
    vib = scene.vibration
    contact_cond = _condition(keep_contacts, first_tap, last_tap)
    ctx = _common(proto, stage_index, np_ranks, contacts=bool(contact_cond))
    comoving = scene.fluid.kind == "water" and scene.fluid.comoving
    phases = [_phase_context(ph) for ph in vib.phases(st.amplitude_m)]
    dt = ctx["dt"]
    e_prev, e_new = stage_modulus(proto, stage_index - 1), stage_modulus(proto, stage_index)
    resettle = first_segment and e_prev != e_new
    ramp = modulus_ramp(e_prev, e_new) if resettle else []
    ctx.update({
        "restart_in": restart_in, "stage_kind": st.kind, "first_tap": first_tap,
        "lid_reselect": scene.cell.lid_reselect and st.kind in overburden.RESELECTING_KINDS,
        "lid_chosen_by": "the last strong tap (the preparation, before one)"
        if scene.cell.lid_reselect else "the preparation (lid_reselect = false)",
        "last_tap": last_tap, "amplitude": st.amplitude_m, "cycles": vib.cycles,
        "waveform": vib.waveform, "frequency": vib.frequency_hz, "envelope": vib.envelope,
        "gamma": vib.gamma(st.amplitude_m), "phases": phases,
        "comoving": comoving and any(not p["still"] for p in phases),
        "density_ratio": scene.fluid.density_ratio(scene.beads),
        "particle_cond": _condition(keep_particles, first_tap, last_tap),
        "contact_cond": contact_cond,
        "resettle": resettle,
        "resettle_moduli": [[_g(e)] * ctx["n_types"] for e in ramp],
        "previous_modulus": stage_modulus(proto, stage_index - 1),
        "resettle_checks": max(1, math.ceil(st.settle_max_s / (ctx["check_steps"] * dt))),
    })
    return environment().get_template("taps.in.j2").render(**ctx)


#: Largest factor by which the modulus changes in one step of a re-settle. Switched at once
#: from 10 MPa to 63 GPa the overlaps hold 6300 x their elastic energy and the pack blows up
#: (seen: kinetic energy 1e-9 J, beads lost); in factors of 2 each step releases at most the
#: energy the contacts held, which the drag and the contact damping take out in ~0.5 ms.
RAMP_FACTOR = 2.0


def modulus_ramp(e_from: float, e_to: float, factor: float = RAMP_FACTOR) -> list[float]:
    """Moduli of a geometric ramp from ``e_from`` (excluded) to ``e_to`` (included)."""
    n = max(1, math.ceil(abs(math.log(e_to / e_from)) / math.log(factor) - 1e-9))
    return [e_from * (e_to / e_from) ** (k / n) for k in range(1, n)] + [e_to]


#: Time since the start of the current drive phase, as a LIGGGHTS expression: ``${s0}`` is
#: substituted once, when the phase's variables are defined (the step the phase starts at).
PHASE_TIME = "((step-${s0})*dt)"


def _phase_context(ph) -> dict[str, Any]:
    """Template values of one drive phase: the viblin terms and the comoving-fluid terms."""
    series = list(zip(ph.amplitudes.tolist(), ph.omegas.tolist(), strict=True))
    vel = _sum([(ck * wk, f"cos({_g(wk)}*{PHASE_TIME})") for ck, wk in series])
    acc = _sum([(-ck * wk * wk, f"sin({_g(wk)}*{PHASE_TIME})") for ck, wk in series])
    return {"cycles": ph.cycles, "series": series, "still": ph.still, "vel_expr": vel,
            "accel_expr": acc}


def _sum(terms: list[tuple[float, str]]) -> str:
    """``c1*f1-c2*f2+...`` with the signs written out (no ``+-``), or ``0``."""
    out = ""
    for c, f in terms:
        sign = "-" if c < 0 else ("+" if out else "")
        out += f"{sign}{_g(abs(c))}*{f}"
    return out or "0"



def relpath(target: Path, start: Path) -> str:
    """``target`` relative to directory ``start`` (decks never hold absolute paths)."""
    return os.path.relpath(target, start)
