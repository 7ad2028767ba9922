"""Where things live in a run directory, and how ``run.h5`` is organised.

A run directory ``RUN/`` holds::

    params.json        canonical parameters of the whole protocol (its hash names the run)
    summary.json       per-tap table and headline numbers (rewritten atomically)
    fit.json           what ``taplab fit`` measured (alpha, beta, tau, the trap model's x)
    run.h5             everything parsed from LIGGGHTS, units as attributes (rewritten atomically)
    figures/*.png      plots written by analyze / fit / model / render
    stages/NN-name/    one folder per stage: deck(s), log(s), restart files, raw dumps
    lock               present while a process works on the run

``run.h5`` layout (every dataset has a ``units`` attribute)::

    /                  attrs: taplab_version, liggghts_version, params_json, run_hash
    /taps/             one row per tap, in order: index, stage, amplitude_m, gamma,
                       phi_surface, phi_bulk, kinetic_energy_J, steps, sliding_fraction,
                       quiet (1: at rest after the tap; 0: the relaxation cap ended it)
    /states/TTTTTT/    a kept rest state after tap TTTTTT (000000 = before the first tap)
        attrs: tap, stage, timestep, time_s
        particles/     id (int64), type (int32), position (n,3) m, radius (n,) m, velocity (n,3) m/s
        pairs/         id_i, id_j (int64), pos_i, pos_j (n,3) m, force, force_normal,
                       force_tangential (n,3) N, history (n,3) m, overlap (n,) m
        walls/         id_particle (int64), id_mesh (int64), id_triangle (int64),
                       pos_contact, pos_particle (n,3) m,
                       force, force_normal, force_tangential (n,3) N
    /analysis/         written by ``taplab analyze`` (contact statistics, yields, packing)
    /fit/              written by ``taplab fit``
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

PARAMS = "params.json"
SUMMARY = "summary.json"
#: Written by ``taplab fit`` (a run's fit, or a sweep's rows, one per member).
FIT = "fit.json"
H5 = "run.h5"
FIGURES = "figures"
STAGES = "stages"
LOCK = "lock"
#: Group of run.h5 (and of a segment's states.h5) holding the kept rest states.
STATES = "states"


def tap_name(tap: int) -> str:
    """``TTTTTT``: the name of a per-tap group (a kept state, its contact analysis)."""
    return f"{tap:06d}"


def state_key(tap: int) -> str:
    """Name of the HDF5 group of the rest state after tap ``tap`` (0 = before any tap)."""
    return f"{STATES}/{tap_name(tap)}"


@dataclass(frozen=True)
class RunLayout:
    """Paths inside one run directory."""

    root: Path

    @property
    def params(self) -> Path:
        return self.root / PARAMS

    @property
    def summary(self) -> Path:
        return self.root / SUMMARY

    @property
    def fit(self) -> Path:
        return self.root / FIT

    @property
    def h5(self) -> Path:
        return self.root / H5

    @property
    def figures(self) -> Path:
        return self.root / FIGURES

    @property
    def lock(self) -> Path:
        return self.root / LOCK

    def stage_dir(self, index: int, name: str) -> Path:
        return self.root / STAGES / f"{index:02d}-{name}"
