"""A tapping protocol: a scene and a sequence of stages, read from TOML and validated.

Stages (``kind``):

``prepare``  insert beads at random in the window and let them sediment into a loose pack
``compact``  strong taps until the packing fraction reaches ``target_phi`` (or ``max_taps``)
``gentle``   ``taps`` gentle taps with an observation schedule
``reset``    ``taps`` strong taps
``null``     ``taps`` null taps: the same duration and relaxation with the cell at rest (the
             control a tap's effect is measured against; ``amplitude_m`` is 0)

Each stage starts from the state the previous one left. A protocol's identity is the SHA-256 of
its canonical JSON inputs (name and description excluded), so that a run directory is keyed by
what was computed, not by what it was called.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from taplab.workflow import schedule
from taplab.workflow.errors import ConfigError, InputError
from taplab.workflow.fields import inputs_only, load, spec, to_dict
from taplab.workflow.scene import Scene


@dataclass(frozen=True)
class Prepare:
    """Random insertion then sedimentation to rest: the loose initial pack.

    Real sedimentation of the 3 cm pile takes ~20 s of simulated time. Here the beads start at
    ``insert_phi`` just above the window's floor and fall with a Stokes drag reduced by
    ``drag_scale`` (terminal speed 1 / drag_scale times the real one, still overdamped impacts),
    then relax with the full drag until quiet. The resulting phi is reported.
    """

    kind: str = spec("prepare", choices=("prepare",))
    seed: int = spec(15485863, lo=10001, hi=2**31 - 1, doc="insertion seed (LIGGGHTS wants a "
                     "prime > 10000; the next prime is used)")
    insert_phi: float = spec(0.3, lo=0.01, hi=0.45, doc="packing fraction of the random "
                             "insertion region")
    drag_scale: float = spec(0.05, lo=0.0, hi=1.0, doc="Stokes drag during the fall, as a "
                             "fraction of the real one")
    settle_max_s: float = spec(0.5, "s", lo=0.0, lo_open=True, hi=100.0,
                               doc="cap on the simulated settling time")

    def validate(self, path: str, source: str | None) -> None:
        return None


TAP_KINDS = ("compact", "gentle", "reset", "null")


@dataclass(frozen=True)
class TapStage:
    """A sequence of taps of one amplitude (compact, gentle or reset)."""

    kind: str = spec("gentle", choices=TAP_KINDS)
    amplitude_m: float = spec(50e-9, "m", lo=0.0, hi=1e-3,
                              doc="cell displacement amplitude (half peak-to-peak) at full "
                              "envelope; 0 for a null tap",
                              source="paper: 50 nm gentle, 300 nm strong")
    taps: int = spec(10, lo=0, hi=10_000_000, doc="number of taps (for compact: the cap)")
    target_phi: float | None = spec(None, lo=0.3, hi=0.76, doc="compact only: stop once "
                                    "phi_surface >= target_phi (checked every check_every taps)")
    check_every: int = spec(1, lo=1, hi=100000, doc="taps between the checks of target_phi "
                            "(compact) or until_quiet (null)")
    until_quiet: int | None = spec(
        None, lo=1, hi=10_000_000, added=True,
        doc="null only: stop at the first check (every check_every taps) at which the last "
        "this many taps all ended with the pile at rest; taps is the cap: a rest that lasts "
        "as long as the pack creeps")
    keep_particles: str = spec("all", doc="schedule of kept particle states (see schedule.py)")
    keep_contacts: str = spec("all", doc="schedule of kept contact states")
    restart_every: int = spec(25, lo=1, hi=10_000_000, doc="taps per LIGGGHTS process: a "
                              "restart file is written after each, and a resumed run restarts "
                              "from the last one")
    youngs_modulus_pa: float | None = spec(None, "Pa", lo=5e6, hi=1e12, doc="this stage's "
                                           "Young's modulus, if not the scene's (e.g. gentle "
                                           "taps at real glass stiffness after a soft "
                                           "compaction); the pack re-settles at it first")
    settle_max_s: float = spec(0.02, "s", lo=0.0, lo_open=True, hi=10.0, doc="cap on the "
                               "re-settling when the modulus changes at this stage")
    dt_fraction: float | None = spec(
        None, lo=0.0, lo_open=True, added=True,
        doc="this stage's time step as a fraction of its Rayleigh time, if not the scene's "
        "(a probe at another dt from the same compacted pack: a paired knob)")
    cycles: int | None = spec(
        None, lo=1, hi=100_000, added=True,
        doc="this stage's cycles per tap, if not the scene's (a null tap lasts as long)")
    force_dt: bool = spec(False, added=True, doc="accept this stage's dt_fraction above the "
                          "scene's numerics.max_stable_fraction")

    def validate(self, path: str, source: str | None) -> None:
        if self.target_phi is not None and self.kind != "compact":
            raise InputError(f"{path}.target_phi", self.target_phi,
                             "only for kind = 'compact'", source)
        if self.until_quiet is not None and self.kind != "null":
            raise InputError(f"{path}.until_quiet", self.until_quiet,
                             "only for kind = 'null' (a rest)", source)
        if self.until_quiet is not None and 0 < self.taps < self.until_quiet:
            raise InputError(f"{path}.until_quiet", self.until_quiet,
                             f"<= taps = {self.taps} (the rest's cap)", source)
        if self.kind == "null" and self.amplitude_m != 0.0:
            raise InputError(f"{path}.amplitude_m", self.amplitude_m,
                             "0 for kind = 'null' (a null tap does not move the cell)", source)
        for name in ("keep_particles", "keep_contacts"):
            schedule.parse(getattr(self, name), max(self.taps, 1), f"{path}.{name}", source)

    @property
    def stops_early(self) -> bool:
        """Whether the stage may end before ``taps``: a compaction to a target, a rest until
        quiet. Its segments are then ``check_every`` taps long and each keeps its contacts."""
        return (self.kind == "compact" and self.target_phi is not None) or \
            (self.kind == "null" and self.until_quiet is not None)

    @property
    def segment_taps(self) -> int:
        """Taps per LIGGGHTS process: ``check_every`` if the stage stops early."""
        return self.check_every if self.stops_early else self.restart_every

    def kept(self, which: str) -> list[int]:
        """1-based taps of this stage whose particle or contact state is kept."""
        text = self.keep_particles if which == "particles" else self.keep_contacts
        return schedule.parse(text, self.taps)


Stage = Prepare | TapStage


def stage_modulus(proto: Protocol, index: int) -> float:
    """Young's modulus (Pa) the beads have during stage ``index``."""
    st = proto.stages[index]
    own = getattr(st, "youngs_modulus_pa", None)
    return proto.scene.beads.youngs_modulus_pa if own is None else own


def stage_scene(proto: Protocol, index: int) -> Scene:
    """The scene as stage ``index`` runs it: its own ``dt_fraction`` and ``cycles``, if set.

    The modulus stays the scene's here (:func:`stage_modulus` gives the stage's): the
    preparation's modulus is what a stage re-settles from.
    """
    st = proto.stages[index]
    scene = proto.scene
    dt = getattr(st, "dt_fraction", None)
    cycles = getattr(st, "cycles", None)
    if dt is not None:
        scene = dataclasses.replace(scene, numerics=dataclasses.replace(
            scene.numerics, dt_fraction=dt, force_dt=True))
    if cycles is not None:
        scene = dataclasses.replace(scene, vibration=dataclasses.replace(
            scene.vibration, cycles=cycles))
    return scene


def stage_timestep(proto: Protocol, index: int) -> tuple[float, int]:
    """(dt, steps per vibration period) of stage ``index``: its modulus, its dt_fraction."""
    return stage_scene(proto, index).timestep(stage_modulus(proto, index))


@dataclass(frozen=True)
class Protocol:
    """A named sequence of stages on one scene."""

    name: str = spec("unnamed")
    description: str = spec("")
    scene: Scene = field(default_factory=Scene)
    stages: list[Any] = field(default_factory=list)

    def validate(self, path: str, source: str | None) -> None:
        if not self.stages:
            raise InputError("stages", [], "at least one stage", source)
        if not isinstance(self.stages[0], Prepare):
            raise InputError("stages[0].kind", getattr(self.stages[0], "kind", None),
                             "'prepare' (a protocol starts from a prepared pack)", source)
        d = self.scene.beads.diameter_m
        for i, st in enumerate(self.stages[1:], start=1):
            if isinstance(st, Prepare):
                raise InputError(f"stages[{i}].kind", "prepare",
                                 "'compact', 'gentle', 'reset' or 'null' after the first "
                                 "stage", source)
            # the walls must stay inside the box, whose margin below the floor is d/2;
            # the square wave overshoots its amplitude by the Gibbs ripple (< 18%)
            if st.amplitude_m > 0.25 * d:
                raise InputError(f"stages[{i}].amplitude_m", st.amplitude_m,
                                 f"<= {0.25 * d:g} m (a quarter bead diameter: a larger "
                                 "motion moves the cell out of the simulation box)", source)
            self._validate_stage_numerics(i, st, source)

    def _validate_stage_numerics(self, i: int, st: TapStage, source: str | None) -> None:
        """A stage's own dt and cycles obey the scene's rules for them."""
        num, vib = self.scene.numerics, self.scene.vibration
        if st.dt_fraction is not None and st.dt_fraction > num.max_stable_fraction \
                and not (st.force_dt or num.force_dt):
            raise InputError(f"stages[{i}].dt_fraction", st.dt_fraction,
                             f"<= scene.numerics.max_stable_fraction = "
                             f"{num.max_stable_fraction:g} (Rayleigh times) unless "
                             f"stages[{i}].force_dt = true", source)
        if st.force_dt and st.dt_fraction is None:
            raise InputError(f"stages[{i}].force_dt", st.force_dt,
                             "only with this stage's own dt_fraction", source)
        if st.cycles is not None and vib.envelope == "ramps" \
                and st.cycles < 2 * vib.ramp_cycles:
            raise InputError(f"stages[{i}].cycles", st.cycles,
                             f">= 2 ramp_cycles = {2 * vib.ramp_cycles} with envelope "
                             "'ramps' (a rising and a falling ramp)", source)

    # -- identity ----------------------------------------------------------------------
    def inputs(self) -> dict[str, Any]:
        """Canonical inputs (no derived values, no name/description)."""
        return {"scene": inputs_only(self.scene),
                "stages": [inputs_only(s) for s in self.stages]}

    def run_hash(self) -> str:
        return digest(self.inputs())

    def stage_hash(self, index: int) -> str:
        """Hash of what stages 0..index depend on: equal for protocols sharing that prefix.

        The preparation does not tap, so of the vibration only the frequency enters its key
        (it sets the time step, a whole fraction of the period).
        """
        scene = inputs_only(self.scene)
        if index == 0:
            scene["vibration"] = {"frequency_hz": self.scene.vibration.frequency_hz}
        return digest({"scene": scene,
                       "stages": [inputs_only(s) for s in self.stages[: index + 1]]})

    def as_dict(self) -> dict[str, Any]:
        """Inputs plus derived values, as written to ``params.json``."""
        scene = to_dict(self.scene)
        scene["cell"].update(self.scene.cell.derived_for(self.scene.beads))
        scene["derived"] = {k: v for k, v in self.scene.derived().items() if k != "cell"}
        stages = []
        for st in self.stages:
            d = to_dict(st)
            if isinstance(st, TapStage):
                own = stage_scene(self, len(stages))
                vib = own.vibration
                d["gamma"] = vib.gamma(st.amplitude_m)
                d["peak_acceleration_m_s2"] = vib.peak_acceleration(st.amplitude_m)
                d["peak_speed_m_s"] = vib.peak_speed(st.amplitude_m)
                e = stage_modulus(self, len(stages))
                dt, n = own.timestep(e)
                d["youngs_modulus_used_pa"] = e
                d["timestep_s"], d["steps_per_period"] = dt, n
                d["dt_fraction_used"] = own.numerics.dt_fraction
                d["cycles_used"] = vib.cycles
            stages.append(d)
        return {"name": self.name, "description": self.description, "scene": scene,
                "stages": stages, "run_hash": self.run_hash()}

    def stage_names(self) -> list[str]:
        return [s.kind for s in self.stages]


def digest(obj: Any) -> str:
    """SHA-256 (first 16 hex digits) of the canonical JSON of ``obj``."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _load_stage(i: int, data: Any, source: str | None) -> Stage:
    path = f"stages[{i}]"
    if not isinstance(data, dict):
        raise InputError(path, data, "a table with a 'kind' key", source)
    kind = data.get("kind")
    if kind == "prepare":
        return load(Prepare, data, path, source)
    if kind == "null" and "amplitude_m" not in data:
        data = {**data, "amplitude_m": 0.0}
    if kind in TAP_KINDS:
        return load(TapStage, data, path, source)
    raise InputError(f"{path}.kind", kind, "one of 'prepare', "
                     + ", ".join(f"'{k}'" for k in TAP_KINDS), source)


def set_path(doc: dict[str, Any], path: str, value: Any, source: str | None = None,
             where: str = "sweep") -> None:
    """Set ``doc[path]`` for a dotted path such as ``stages[1].taps``.

    An index may be a slice, ``stages[4:]`` or ``stages[3:6]``: the rest of the path is set in
    every stage of it (a knob applied to every stage of the probe). ``where`` names the table
    the path came from in an error (``sweep``, ``cells[2].set``).
    """
    def fail() -> InputError:
        return InputError(f"{where}.{path}", value, "a path to an existing key, e.g. "
                          "'stages[1].taps', 'stages[4:].dt_fraction' or "
                          "'scene.beads.friction'", source)

    def walk(node: Any, parts: list[str]) -> None:
        part, rest = parts[0], parts[1:]
        name, _, idx = part.partition("[")
        if name:
            if not isinstance(node, dict):
                raise fail()
            if not idx and not rest:
                node[name] = value
                return
            node = node.setdefault(name, [] if idx else {})
        if not idx:
            walk(node, rest)
            return
        if not isinstance(node, list) or not idx.endswith("]"):
            raise fail()
        index = idx[:-1]
        try:
            if ":" in index:
                lo, _, hi = index.partition(":")
                picked = range(len(node))[slice(int(lo) if lo else None,
                                                int(hi) if hi else None)]
                if not picked:
                    raise fail()
            else:
                picked = [int(index)]
                _ = node[picked[0]]  # an index out of range is the user's error
        except (ValueError, IndexError):
            raise fail() from None
        for k in picked:
            if rest:
                walk(node[k], rest)
            else:
                node[k] = copy.deepcopy(value)

    walk(doc, path.split("."))


def variants(data: Any, source: str | None = None) -> list[tuple[str, Protocol]]:
    """The protocols a document describes: one, or one per value of its ``sweep`` table.

    A ``sweep = { "stages[1].taps" = [0, 5, 15] }`` table makes one protocol per value, labelled
    ``taps=0`` etc.; each is validated and hashed on its own.
    """

    if not isinstance(data, dict):
        raise InputError("<top>", data, "a TOML document", source)
    sweep = data.get("sweep")
    if sweep is None:
        return [("", from_dict(data, source))]
    if not isinstance(sweep, dict) or len(sweep) != 1:
        raise InputError("sweep", sweep, "a table with one key (a dotted path) and a list of "
                         "values", source)
    (path, values), = sweep.items()
    if not isinstance(values, list) or not values:
        raise InputError(f"sweep.{path}", values, "a non-empty list of values", source)
    base = {k: v for k, v in data.items() if k != "sweep"}
    out = []
    for v in values:
        doc = copy.deepcopy(base)
        set_path(doc, path, v, source)
        label = f"{path.rsplit('.', 1)[-1]}={v}"
        if "/" in label or any(ord(c) < 32 or ord(c) == 127 for c in label):
            # each variant runs in OUT/LABEL
            raise InputError(f"sweep.{path}", v, "values whose text has no '/' or control "
                             "characters (each one names a directory)", source)
        proto = from_dict(doc, source)
        out.append((label, dataclasses.replace(proto, name=f"{proto.name}[{label}]")))
    return out


def from_dict(data: Any, source: str | None = None) -> Protocol:
    """Build and validate a :class:`Protocol` from a parsed TOML document (without sweep)."""
    if not isinstance(data, dict):
        raise InputError("<top>", data, "a TOML document", source)
    if "sweep" in data:
        raise InputError("sweep", data["sweep"], "no sweep here: this document describes "
                         "several protocols (use read_variants)", source)
    raw_stages = data.get("stages", [])
    if not isinstance(raw_stages, list):
        raise InputError("stages", raw_stages, "an array of tables ([[stages]])", source)
    stages = [_load_stage(i, s, source) for i, s in enumerate(raw_stages)]
    rest = {k: v for k, v in data.items() if k != "stages"}
    unknown = sorted(set(rest) - {"name", "description", "scene"})
    if unknown:
        raise InputError(unknown[0] or '""', rest[unknown[0]],
                         "no such key; known keys: description, name, scene, stages", source)
    scene = load(Scene, rest.get("scene", {}), "scene", source)
    name = rest.get("name", "unnamed")
    desc = rest.get("description", "")
    for key, val in (("name", name), ("description", desc)):
        if not isinstance(val, str):
            raise InputError(key, val, "a string", source)
    # the name becomes a directory name (runs/NAME-HASH): no separator, no control character
    if "/" in name or any(ord(c) < 32 or ord(c) == 127 for c in name):
        raise InputError("name", name, "a string without '/' or control characters", source)
    proto = Protocol(name=name, description=desc, scene=scene, stages=stages)
    proto.validate("", source)
    return proto


def shipped() -> dict[str, Path]:
    """Protocol files shipped in ``taplab.inputs/protocols`` by name."""
    root = resources.files("taplab.inputs") / "protocols"
    return {Path(p.name).stem: Path(str(p)) for p in root.iterdir() if p.name.endswith(".toml")}


def resolve(name_or_path: str) -> Path:
    """A protocol file from a path, or the name of a shipped protocol.

    A directory is never a protocol: ``taplab run fig3-window`` beside a run directory of that
    name (``--out fig3-window``) still means the shipped protocol.
    """
    p = Path(name_or_path)
    table = shipped()
    if p.suffix == ".toml" or p.is_file() or (p.exists() and name_or_path not in table):
        if not p.exists():
            raise ConfigError(f"protocol file {p} does not exist")
        if p.is_dir():
            raise ConfigError(f"{p} is a directory, not a protocol file (.toml) "
                              f"(shipped protocols: {', '.join(sorted(table))})")
        return p
    if name_or_path in table:
        return table[name_or_path]
    raise ConfigError(f"no protocol file {name_or_path!r} and no shipped protocol of that name "
                      f"(shipped: {', '.join(sorted(table))})")


def load_document(name_or_path: str) -> tuple[dict[str, Any], str]:
    """A protocol file (or shipped name) parsed as TOML: (document, its path), unvalidated."""
    path = resolve(name_or_path)
    try:
        return tomllib.loads(path.read_text()), str(path)
    except tomllib.TOMLDecodeError as exc:
        raise InputError("<toml>", str(path), f"valid TOML ({exc})", str(path)) from None
    except UnicodeDecodeError:
        raise InputError("<toml>", str(path), "a UTF-8 text file", str(path)) from None
    except OSError as exc:  # a directory, no permission
        raise InputError("<toml>", str(path), f"a readable file ({exc.strerror})",
                         str(path)) from None


def read_variants(name_or_path: str) -> list[tuple[str, Protocol]]:
    """Read a protocol file: [(label, protocol)], one entry per sweep value ("" if none)."""
    data, source = load_document(name_or_path)
    return variants(data, source)


def read(name_or_path: str) -> Protocol:
    """Read and validate a protocol file (or shipped protocol name) without a sweep."""
    found = read_variants(name_or_path)
    if len(found) != 1:
        raise InputError("sweep", [lbl for lbl, _ in found], "a protocol without sweep here; "
                         "this file describes several runs", found[0][1].name)
    return found[0][1]


def replace_stage(proto: Protocol, index: int, **changes: Any) -> Protocol:
    """A copy of ``proto`` with stage ``index`` changed (for tests and benchmarks)."""
    stages = list(proto.stages)
    stages[index] = dataclasses.replace(stages[index], **changes)
    return dataclasses.replace(proto, stages=stages)
