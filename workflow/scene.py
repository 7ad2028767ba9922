"""The simulated scene: beads, fluid, cell window, vibration, relaxation and numerics (SI).

Defaults cite their source: the paper (Kabla & Debregeas, PRL 92, 035501, 2004), the material
handbook values collected in ``shared/notes/physics.md``, or the benchmark that chose a scaled
value. Derived quantities (reduced gravity, Stokes drag, Rayleigh time, peak acceleration) are
computed here once and written next to the inputs in ``params.json``.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from taplab.workflow import drive, overburden
from taplab.workflow.errors import InputError
from taplab.workflow.fields import spec

G0 = 9.80665  # m/s^2, standard gravity


@dataclass(frozen=True)
class Beads:
    """Glass beads."""

    diameter_m: float = spec(45e-6, "m", lo=5e-6, hi=5e-3, doc="mean bead diameter",
                             source="paper: 45 ± 2 µm")
    diameter_std_m: float = spec(2e-6, "m", lo=0.0, hi=1e-3,
                                 doc="standard deviation of the diameter", source="paper: ± 2 µm")
    size_classes: int = spec(5, lo=1, hi=9, doc="discrete size classes approximating the "
                             "Gaussian size distribution (LIGGGHTS templates are monodisperse)")
    density_kg_m3: float = spec(2500.0, "kg/m^3", lo=100.0, hi=20000.0, source="soda-lime glass")
    youngs_modulus_pa: float = spec(1e7, "Pa", lo=5e6, hi=1e12, doc="scaled (simulated) "
                                    "Young's modulus; above 1e9 Pa (LIGGGHTS' SI check) the "
                                    "decks set hard_particles yes",
                                    source="benchmarks/bench_dem_knobs.py cost-error map")
    youngs_modulus_real_pa: float = spec(63e9, "Pa", lo=1e9, hi=1e12,
                                         doc="real glass modulus, for reference and scaling",
                                         source="soda-lime glass 63-70 GPa")
    poisson_ratio: float = spec(0.25, lo=0.0, hi=0.5, hi_open=True, source="glass 0.22-0.25")
    friction: float = spec(0.5, lo=0.0, hi=2.0, doc="bead-bead and bead-wall sliding friction",
                           source="wet glass 0.1-0.5; DEM practice 0.3-0.5")
    restitution: float = spec(0.5, lo=0.05, hi=1.0, doc="normal restitution of the contact "
                              "damping (collisions in water are overdamped anyway: St ~ 0.01); "
                              "lower values stand in for the lubrication damping of a wet "
                              "contact")
    rolling_friction: float = spec(0.0, lo=0.0, hi=1.0, doc="coefficient of rolling friction "
                                   "(LIGGGHTS' cdt model: a constant torque mu_r k_n delta R* "
                                   "against rolling; 0 = none)",
                                   source="a measured knob: benchmarks/bench_dem_knobs.py")

    def classes(self) -> tuple[np.ndarray, np.ndarray]:
        """Diameters (m) and number weights of the discrete size classes.

        The classes sit at equal steps over mean ± 2 std, weighted by the Gaussian; one class
        when the spread is zero.
        """
        n = self.size_classes
        if n == 1 or self.diameter_std_m == 0.0:
            return np.array([self.diameter_m]), np.array([1.0])
        z = np.linspace(-2.0, 2.0, n)
        w = np.exp(-0.5 * z**2)
        return self.diameter_m + z * self.diameter_std_m, w / w.sum()

    @property
    def mass_kg(self) -> float:
        """Mass of a bead of mean diameter."""
        return self.density_kg_m3 * math.pi / 6.0 * self.diameter_m**3

    @property
    def shear_modulus_pa(self) -> float:
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))

    def rayleigh_time_s(self, youngs_modulus_pa: float | None = None) -> float:
        """Rayleigh time of the smallest class (LIGGGHTS convention, fix check/timestep/gran)."""
        e = self.youngs_modulus_pa if youngs_modulus_pa is None else youngs_modulus_pa
        g = e / (2.0 * (1.0 + self.poisson_ratio))
        r = 0.5 * float(self.classes()[0].min())
        return math.pi * r * math.sqrt(self.density_kg_m3 / g) / (
            0.1631 * self.poisson_ratio + 0.8766)

    def validate(self, path: str, source: str | None) -> None:
        if self.diameter_m - 2 * self.diameter_std_m <= 0 and self.size_classes > 1:
            raise InputError(f"{path}.diameter_std_m", self.diameter_std_m,
                             f"< diameter_m / 2 = {self.diameter_m / 2:g} m", source)

    def derived(self) -> dict[str, object]:
        d, w = self.classes()
        return {"class_diameters_m": d.tolist(), "class_weights": w.tolist(),
                "mass_kg": self.mass_kg, "rayleigh_time_s": self.rayleigh_time_s(),
                "rayleigh_time_real_s": self.rayleigh_time_s(self.youngs_modulus_real_pa),
                "modulus_scaling": self.youngs_modulus_pa / self.youngs_modulus_real_pa}


@dataclass(frozen=True)
class Fluid:
    """Interstitial fluid: water (buoyancy, Stokes drag) or none (dry)."""

    kind: str = spec("water", choices=("water", "dry"), source="paper: saturated with water")
    density_kg_m3: float = spec(998.0, "kg/m^3", lo=0.0, hi=5000.0, source="water at 20 °C")
    viscosity_pa_s: float = spec(1.0e-3, "Pa s", lo=0.0, hi=10.0, source="water at 20 °C")
    comoving: bool = spec(True, doc="the fluid moves with the vibrated cell: drag acts on the "
                          "velocity relative to the cell and the fluid's pressure gradient "
                          "follows the cell's acceleration")

    def reduced_gravity(self, beads: Beads) -> float:
        """Buoyancy-reduced gravity g' = g (1 - rho_f / rho_p) (m/s^2)."""
        if self.kind == "dry":
            return G0
        return G0 * (1.0 - self.density_kg_m3 / beads.density_kg_m3)

    def drag_coefficient(self, diameter_m: float) -> float:
        """Stokes drag coefficient 3 pi eta d (N s/m); zero when dry."""
        if self.kind == "dry":
            return 0.0
        return 3.0 * math.pi * self.viscosity_pa_s * diameter_m

    def density_ratio(self, beads: Beads) -> float:
        return 0.0 if self.kind == "dry" else self.density_kg_m3 / beads.density_kg_m3

    def validate(self, path: str, source: str | None) -> None:
        return None


@dataclass(frozen=True)
class Cell:
    """The real cell (reference) and the simulated window of it.

    x is the 10 mm width, y the 2 mm thickness (glass walls in the experiment), z is vertical.
    """

    real_height_m: float = spec(30e-3, "m", lo=0.0, lo_open=True, source="paper: 30 mm cell")
    real_width_m: float = spec(10e-3, "m", lo=0.0, lo_open=True, source="paper: 10 mm")
    real_thickness_m: float = spec(2e-3, "m", lo=0.0, lo_open=True, source="paper: 2 mm")
    probe_depth_m: float = spec(20e-3, "m", lo=0.0, source="paper: laser 2 cm below the surface")
    window_x_diameters: float = spec(8.0, lo=4.0, hi=1000.0, doc="simulated width along x")
    window_y_diameters: float = spec(8.0, lo=4.0, hi=1000.0, doc="simulated thickness along y")
    periodic_x: bool = spec(True, doc="periodic along x (else glass walls)")
    periodic_y: bool = spec(False, doc="periodic along y (else glass walls, as in the cell)")
    fill_height_diameters: float = spec(10.0, lo=2.0, hi=10000.0,
                                        doc="pile height aimed at, sets the bead count")
    fill_phi: float = spec(0.58, lo=0.3, hi=0.74, doc="packing fraction assumed when the bead "
                           "count is derived from the fill height (a loose pack)")
    n_particles: int = spec(0, lo=0, hi=100_000_000,
                            doc="bead count; 0 derives it from fill height and fill_phi")
    overburden: str = spec("janssen", choices=overburden.MODELS, doc="how the pile above "
                           "the window loads it at probe_depth_m, when lid_pressure_pa is not "
                           "given: 'janssen' (the cell's walls carry part of the weight), "
                           "'hydrostatic' (they carry none) or 'none' (a free surface)",
                           source="benchmarks/bench_janssen.py: the walls' share of the "
                           "weight in a DEM column; docs/simulation.md")
    overburden_phi: float = spec(0.6, lo=0.3, hi=0.74, doc="packing fraction of the pile "
                                 "above the window", source="paper: phi_s 0.58-0.64")
    janssen_mu_k: float = spec(0.06, lo=0.0, hi=2.0, doc="mu_w K of Janssen's law: the "
                               "mobilised bead-wall friction times the ratio of horizontal to "
                               "vertical stress", source="benchmarks/bench_janssen.py: a DEM "
                               "column of these beads and walls, 0.077 prepared, 0.060 after "
                               "taps (fully mobilised mu_w = 0.5, K = 0.5 would be 0.25)")
    lid_pressure_pa: float | None = spec(None, "Pa", lo=0.0, hi=1e4, doc="overburden of the "
                                         "pile above the window, carried by the beads of its "
                                         "top layer (top lid_layer_diameters) as a shared "
                                         "downward force; 0 = free surface; unset: from "
                                         "'overburden' (janssen ~94 Pa, hydrostatic ~177 Pa "
                                         "at 2 cm)")
    lid_layer_diameters: float = spec(1.5, lo=0.5, hi=10.0, doc="thickness of the top layer "
                                      "that carries the overburden")
    lid_reselect: bool = spec(True, doc="re-select the loaded top layer from the pile at rest "
                              "before every strong tap (compact and reset stages), so that "
                              "the overburden stays on top; gentle and null taps keep the "
                              "layer the last strong tap left; false "
                              "keeps the beads chosen at preparation, which (each carrying "
                              "~170 times its own buoyant weight in the reference window) "
                              "sink through the pile under strong taps and leave an unloaded "
                              "surface above them",
                              source="docs/results.md, 2026-12-17: after 120 strong taps the "
                              "median loaded bead had sunk 1.6 diameters and every bead the "
                              "gentle taps moved was one of the unloaded ones above")

    def validate(self, path: str, source: str | None) -> None:
        return None

    def window(self, beads: Beads) -> tuple[float, float]:
        d = beads.diameter_m
        return self.window_x_diameters * d, self.window_y_diameters * d

    def count(self, beads: Beads) -> int:
        """Number of beads to insert."""
        if self.n_particles:
            return self.n_particles
        lx, ly = self.window(beads)
        d, w = beads.classes()
        mean_vol = float(np.sum(w * math.pi / 6.0 * d**3))
        h = self.fill_height_diameters * beads.diameter_m
        return max(1, round(self.fill_phi * lx * ly * h / mean_vol))

    def derived_for(self, beads: Beads) -> dict[str, object]:
        lx, ly = self.window(beads)
        return {"window_x_m": lx, "window_y_m": ly,
                "fill_height_m": self.fill_height_diameters * beads.diameter_m,
                "n_particles_used": self.count(beads),
                "walls": self.walls()}

    def walls(self) -> list[str]:
        """Names of the walls of the simulated window (all move with the piezo)."""
        out = ["bottom"]
        if not self.periodic_x:
            out += ["x_lo", "x_hi"]
        if not self.periodic_y:
            out += ["y_lo", "y_hi"]
        return out


@dataclass(frozen=True)
class Vibration:
    """One tap: a train of vibration cycles of the whole cell along z, under an envelope.

    The motion of one tap is described in :mod:`taplab.workflow.drive`: the carrier (a square
    wave's first odd harmonics, or a sine) times a smooth envelope, so that the cell starts
    and ends each tap at rest, without the velocity jumps of a series switched on and off.
    """

    waveform: str = spec("square", choices=("square", "sine"),
                         source="paper: square wave from a piezo")
    frequency_hz: float = spec(1000.0, "Hz", lo=0.0, lo_open=True, hi=1e6,
                               source="paper: 1 kHz")
    cycles: int = spec(4, lo=1, hi=100_000, doc="cycles per tap (paper: 100, i.e. 100 ms)",
                       source="scaled; benchmarks/bench_dem_knobs.py")
    harmonics: int = spec(1, lo=1, hi=30, doc="odd harmonics kept in the square wave (its "
                          "peak acceleration is set by them: the piezo's bandwidth). 1 keeps "
                          "the fundamental, 4A/pi: Gamma = 0.26 at 50 nm, 1.54 at 300 nm",
                          source="measured: with 3 or 5 harmonics (Gamma 2.0 / 5.6 at 50 nm) "
                          "the 50 nm taps compact the pack and slide ~all contacts, unlike "
                          "the paper's gentle taps; see docs/simulation.md")
    envelope: str = spec("ramps", choices=drive.ENVELOPES, doc="envelope of the train: "
                         "'ramps' (raised-cosine ramps of ramp_cycles at both ends), 'hann' "
                         "(sin^2 over the whole tap) or 'none' (switched on and off at full "
                         "speed: two velocity jumps per tap, kept as a control)",
                         source="a piezo's square wave leaves the cell at rest between "
                         "edges: a tap starts and ends at rest")
    ramp_cycles: int = spec(1, lo=1, hi=10_000, doc="length of each ramp of the 'ramps' "
                            "envelope, in cycles (cycles >= 2 ramp_cycles)")

    def validate(self, path: str, source: str | None) -> None:
        if self.envelope == "ramps" and self.cycles < 2 * self.ramp_cycles:
            raise InputError(f"{path}.cycles", self.cycles,
                             f">= 2 ramp_cycles = {2 * self.ramp_cycles} with envelope "
                             "'ramps' (a rising and a falling ramp)", source)
        terms = 1 if self.waveform == "sine" else self.harmonics
        if self.envelope != "none" and 3 * terms > drive.MAX_TERMS:
            raise InputError(f"{path}.harmonics", self.harmonics,
                             f"<= {drive.MAX_TERMS // 3} with an envelope (each harmonic "
                             f"becomes 3 sines; LIGGGHTS' viblin takes {drive.MAX_TERMS})",
                             source)

    def phases(self, amplitude_m: float) -> list[drive.Phase]:
        """The sine-series phases of one tap (:func:`taplab.workflow.drive.phases`)."""
        return _phases(self, float(amplitude_m))

    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_hz

    def kinematics(self, amplitude_m: float, t: np.ndarray) -> tuple[np.ndarray, ...]:
        """Commanded displacement, velocity and acceleration at times ``t`` since the tap
        began (zero outside the tap)."""
        return drive.tap_kinematics(self.phases(amplitude_m), self.frequency_hz, t)

    def peak_acceleration(self, amplitude_m: float) -> float:
        """Peak |acceleration| of the commanded motion over the whole tap (m/s^2)."""
        return _peak_acceleration(self, float(amplitude_m))

    def peak_speed(self, amplitude_m: float) -> float:
        """Peak |velocity| of the commanded motion over the whole tap (m/s)."""
        return drive.peak_speed(self.phases(amplitude_m), self.frequency_hz, self.harmonics)

    def gamma(self, amplitude_m: float) -> float:
        """Reduced peak acceleration Gamma = a_max / g over the whole tap."""
        return self.peak_acceleration(amplitude_m) / G0


@functools.lru_cache(maxsize=256)
def _phases(vib: Vibration, amplitude_m: float) -> list[drive.Phase]:
    return drive.phases(vib.waveform, vib.harmonics, vib.frequency_hz, vib.cycles,
                        vib.envelope, vib.ramp_cycles, amplitude_m)


@functools.lru_cache(maxsize=256)
def _peak_acceleration(vib: Vibration, amplitude_m: float) -> float:
    # cached: every tap record of a run carries its Gamma
    return drive.peak_acceleration(vib.phases(amplitude_m), vib.frequency_hz, vib.harmonics)


@dataclass(frozen=True)
class Relaxation:
    """After a tap, run until the pile is quiet (checked inside LIGGGHTS), with a cap."""

    quiet_ratio: float = spec(1e-9, lo=0.0, lo_open=True, hi=1e-2, doc="quiet when the kinetic "
                              "energy per bead is below this fraction of m g' d")
    check_interval_s: float = spec(0.25e-3, "s", lo=0.0, lo_open=True, hi=1.0,
                                   doc="how often the quiet test runs")
    min_s: float = spec(0.5e-3, "s", lo=0.0, hi=10.0, doc="relax at least this long")
    max_s: float = spec(20e-3, "s", lo=0.0, lo_open=True, hi=100.0,
                        doc="cap on the relaxation after one tap")
    blowup_ratio: float = spec(100.0, lo=1.0, doc="the run is stopped as blown up when the "
                               "kinetic energy per bead exceeds this multiple of the larger of "
                               "m g' d and the bead's kinetic energy at the cell's peak speed "
                               "(a blown-up pack gains ~1e4)")

    def validate(self, path: str, source: str | None) -> None:
        if self.min_s > self.max_s:
            raise InputError(f"{path}.min_s", self.min_s, f"<= max_s = {self.max_s:g} s", source)


@dataclass(frozen=True)
class Numerics:
    """Time step and neighbour lists."""

    dt_fraction: float = spec(0.15, lo=0.0, lo_open=True, doc="time step as a fraction of the "
                              "Rayleigh time (then shortened so a vibration period is a whole "
                              "number of steps)", source="notes: safe 0.1-0.2 t_R")
    max_stable_fraction: float = spec(0.3, lo=0.0, lo_open=True, hi=1.0, doc="largest "
                                      "dt_fraction accepted without force_dt",
                                      source="notes: stable to ~0.5 t_R in a hard impact test")
    force_dt: bool = spec(False, doc="accept a dt_fraction above max_stable_fraction")
    skin_diameters: float = spec(0.2, lo=0.01, hi=2.0, doc="neighbour skin in bead diameters")
    processors: str = spec("auto", doc="LIGGGHTS processors grid, e.g. '2 2 1'; 'auto' is "
                           "'* * 1': the box is ~2x the pile's height and equal z slabs would "
                           "leave the upper ranks without beads")

    def validate(self, path: str, source: str | None) -> None:
        if self.dt_fraction > self.max_stable_fraction and not self.force_dt:
            raise InputError(f"{path}.dt_fraction", self.dt_fraction,
                             f"<= max_stable_fraction = {self.max_stable_fraction:g} (Rayleigh "
                             "times) unless force_dt = true", source)
        if self.processors != "auto":
            parts = self.processors.split()
            if len(parts) != 3 or any(not (p == "*" or p.isdigit()) for p in parts):
                raise InputError(f"{path}.processors", self.processors,
                                 "'auto' or three entries, each an integer or '*'", source)


@dataclass(frozen=True)
class Scene:
    """Everything physical and numerical that the stages share."""

    beads: Beads = field(default_factory=Beads)
    fluid: Fluid = field(default_factory=Fluid)
    cell: Cell = field(default_factory=Cell)
    vibration: Vibration = field(default_factory=Vibration)
    relaxation: Relaxation = field(default_factory=Relaxation)
    numerics: Numerics = field(default_factory=Numerics)

    def validate(self, path: str, source: str | None) -> None:
        p = self.lid_pressure()
        if p > 1e4:
            raise InputError(f"{path}.cell.probe_depth_m", self.cell.probe_depth_m,
                             f"a depth whose overburden is <= 1e4 Pa (here {p:.4g} Pa)", source)

    # -- derived numbers shared by the deck and the report -------------------------------
    @property
    def gravity(self) -> float:
        return self.fluid.reduced_gravity(self.beads)

    def timestep(self, youngs_modulus_pa: float | None = None) -> tuple[float, int]:
        """(dt, steps per vibration period): dt <= dt_fraction t_R, a period whole steps.

        ``youngs_modulus_pa`` is a stage's own modulus, when it differs from the scene's.
        """
        target = self.numerics.dt_fraction * self.beads.rayleigh_time_s(youngs_modulus_pa)
        period = 1.0 / self.vibration.frequency_hz
        n = max(1, math.ceil(period / target - 1e-9))
        return period / n, n

    def lid_pressure(self) -> float:
        """The overburden on the window's top layer (Pa): given, or from the pile above.

        Janssen's law uses the real cell's cross-section and the measured mu_w K (see
        :mod:`taplab.workflow.overburden`).
        """
        c = self.cell
        if c.lid_pressure_pa is not None:
            return c.lid_pressure_pa
        rho = self.beads.density_kg_m3 - (0.0 if self.fluid.kind == "dry"
                                          else self.fluid.density_kg_m3)
        return overburden.pressure(c.overburden, c.probe_depth_m, c.overburden_phi, rho, G0,
                                   c.real_width_m, c.real_thickness_m, c.janssen_mu_k)

    def energy_scale(self) -> float:
        """m g' d of a mean bead (J): the unit of the quiet and blow-up thresholds."""
        return self.beads.mass_kg * self.gravity * self.beads.diameter_m

    def quiet_energy(self) -> float:
        """Kinetic energy (J) below which the pile is at rest after a tap (the deck's test).

        A relaxation ends at the first check below it, or at the cap ``relaxation.max_s``
        with the pile still moving: a tap whose final kinetic energy is not below it was
        ended by the cap.
        """
        return self.relaxation.quiet_ratio * self.energy_scale() * self.cell.count(self.beads)

    def derived(self) -> dict[str, object]:
        dt, n = self.timestep()
        b = self.beads
        stokes = self.fluid.drag_coefficient(b.diameter_m)
        return {
            "reduced_gravity_m_s2": self.gravity,
            "stokes_drag_n_s_m": stokes,
            "stokes_time_s": (b.mass_kg / stokes) if stokes else None,
            "settling_speed_m_s": (b.mass_kg * self.gravity / stokes) if stokes else None,
            "timestep_s": dt,
            "steps_per_period": n,
            "dt_over_rayleigh": dt / b.rayleigh_time_s(),
            "energy_scale_j": self.energy_scale(),
            "lid_pressure_pa": self.lid_pressure(),
            "cell": self.cell.derived_for(b),
        }
