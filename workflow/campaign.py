"""A campaign: cells of packs that accumulate, pack by pack, across sessions and machines.

A campaign file (TOML, shipped in ``taplab.inputs/campaigns`` or given as a path) names its
cells. A cell is a protocol (a shipped name or a file), the member of its sweep where it has
one, overrides (``set``: dotted paths as a sweep's, ``stages[4:].dt_fraction`` included) and
how many packs it wants. A cell's pack K is replica K of the cell's protocol
(:func:`taplab.workflow.replicas.seed_of`), so pack K of every cell of one protocol starts from
the same prepared pack, and a cell whose overrides leave the early stages alone shares their
stage keys with its ``base`` cell: its knob is a paired difference on the same compacted pack.

Each finished pack leaves a record in the ledger (:mod:`taplab.workflow.ledger`); what runs
next is chosen by the cells' ``priority`` (1 first) and the packs missing from the ledger.
"""

from __future__ import annotations

import copy
import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from taplab.workflow import replicas
from taplab.workflow.errors import ConfigError, InputError
from taplab.workflow.fields import load, spec
from taplab.workflow.protocol import (
    Prepare,
    Protocol,
    TapStage,
    from_dict,
    load_document,
    set_path,
    stage_scene,
    stage_timestep,
)


def _safe_name(path: str, value: str, source: str | None) -> None:
    """A name that becomes a directory: no separator, no dot-only name, no control char."""
    if (not value or value in (".", "..") or "/" in value
            or any(ord(c) < 32 or ord(c) == 127 for c in value)):
        raise InputError(path, value, "a non-empty name without '/' or control characters "
                         "(it names a directory)", source)


@dataclass(frozen=True)
class Cell:
    """One cell of a campaign: a protocol, its overrides and the packs it wants."""

    name: str = spec("", doc="the cell's name (a directory of the ledger and of the runs)")
    protocol: str = spec("", doc="a shipped protocol's name, or a file relative to the "
                         "campaign file")
    member: str | None = spec(None, doc="the member of the protocol's sweep (e.g. 'taps=20'); "
                              "required when the protocol has a sweep")
    # spec() returns a dataclasses.field; the default None is immutable
    overrides: dict | None = spec(  # noqa: RUF009
        None, doc="the file's 'set' table: dotted paths (as a sweep's: 'stages[5].taps', "
        "'stages[4:].dt_fraction') and their values")
    packs: int = spec(1, lo=1, hi=10_000, doc="packs wanted (pack K is replica K: its seed "
                      "is derived as --replicas derives it)")
    priority: int = spec(1, lo=1, hi=1_000_000, doc="order of the runs: 1 first")
    base: str | None = spec(None, doc="the cell this one differs from by one knob: the report "
                            "pairs their packs K")
    description: str = spec("", doc="what the cell is for")

    def validate(self, path: str, source: str | None) -> None:
        _safe_name(f"{path}.name", self.name, source)
        if not self.protocol:
            raise InputError(f"{path}.protocol", self.protocol, "a shipped protocol's name or "
                             "a protocol file", source)

    @property
    def knobs(self) -> dict[str, Any]:
        """The overrides as a plain mapping (empty without any)."""
        return dict(self.overrides or {})


@dataclass(frozen=True)
class Campaign:
    """A named list of cells (:class:`Cell`), read from a campaign file."""

    name: str = spec("", doc="the campaign's name (a directory of the ledger)")
    description: str = spec("")
    cells: list[Cell] = field(default_factory=list)
    source: str | None = spec(None, doc="the file it was read from (set by the reader)")

    def validate(self, path: str, source: str | None) -> None:
        _safe_name("name", self.name, source)
        if not self.cells:
            raise InputError("cells", [], "at least one [[cells]] table", source)
        names = [c.name for c in self.cells]
        for i, c in enumerate(self.cells):
            if names.index(c.name) != i:
                raise InputError(f"cells[{i}].name", c.name, "a name no other cell has", source)
            if c.base is not None and (c.base not in names or c.base == c.name):
                raise InputError(f"cells[{i}].base", c.base, "the name of another cell: "
                                 + ", ".join(n for n in names if n != c.name), source)

    # -- cells ---------------------------------------------------------------------------
    def cell(self, name: str) -> Cell:
        """The cell called ``name``; an :class:`InputError` naming the known ones otherwise."""
        for c in self.cells:
            if c.name == name:
                return c
        raise InputError("--cell", name, f"a cell of campaign {self.name!r}: "
                         + ", ".join(c.name for c in self.cells))

    def index(self, name: str) -> int:
        return [c.name for c in self.cells].index(name)

    def protocol(self, cell: Cell | str, pack: int = 1) -> Protocol:
        """The protocol of ``cell``'s pack ``pack``: replica ``pack`` of the cell's protocol.

        Raises
        ------
        InputError
            For a pack outside ``1..cell.packs``, or overrides that do not apply.
        """
        c = self.cell(cell) if isinstance(cell, str) else cell
        if isinstance(pack, bool) or not isinstance(pack, int) or not 1 <= pack <= c.packs:
            raise InputError("--pack", pack, f"an integer in [1, {c.packs}] (cell "
                             f"{c.name!r} wants {c.packs} packs)")
        proto = cell_protocol(self, c)
        _, member = replicas.members(proto, pack)[pack - 1]
        return member

    def base_protocol(self, cell: Cell | str) -> Protocol:
        """The cell's protocol with the protocol's own seed (pack 1's)."""
        return cell_protocol(self, self.cell(cell) if isinstance(cell, str) else cell)


def cell_protocol(camp: Campaign, cell: Cell) -> Protocol:
    """The protocol a cell runs (before its packs' seeds): sweep member, then overrides."""
    where = f"cells[{camp.index(cell.name)}]"
    base_dir = Path(camp.source).parent if camp.source else Path.cwd()
    ref = cell.protocol
    local = base_dir / ref
    doc, src = load_document(str(local) if ref.endswith(".toml") and local.is_file() else ref)
    doc = copy.deepcopy(doc)
    sweep = doc.pop("sweep", None)
    if sweep is not None:
        (path, values), = sweep.items()
        labels = {f"{path.rsplit('.', 1)[-1]}={v}": v for v in values}
        if cell.member not in labels:
            raise InputError(f"{where}.member", cell.member, "a member of the protocol's "
                             "sweep: " + ", ".join(labels), camp.source)
        set_path(doc, path, labels[cell.member], src)
    elif cell.member is not None:
        raise InputError(f"{where}.member", cell.member, f"nothing: protocol {ref!r} has no "
                         "sweep", camp.source)
    for path, value in cell.knobs.items():
        set_path(doc, path, value, camp.source, where=f"{where}.set")
    proto = from_dict(doc, src)
    label = f"{camp.name}/{cell.name}"
    return dataclasses.replace(proto, name=f"{proto.name}[{label}]")


#: The root of the packs' run directories when neither ``--runs`` nor ``$TAPLAB_RUNS`` names one.
DEFAULT_RUNS = "runs"


def runs_root(given: str | os.PathLike[str] | None = None) -> Path:
    """The root of the packs' run directories: ``given``, else ``$TAPLAB_RUNS``, else
    ``./runs`` (set it once where run directories live apart from the checkout)."""
    return Path(given or os.environ.get("TAPLAB_RUNS") or DEFAULT_RUNS)


def pack_dir(runs_root: Path, camp: Campaign, cell: str, pack: int) -> Path:
    """The run directory of a pack: ``RUNS/CAMPAIGN/CELL/replica=K``."""
    return Path(runs_root) / camp.name / cell / replicas.label(pack)


# -- files ---------------------------------------------------------------------------------
def shipped() -> dict[str, Path]:
    """Campaign files shipped in ``taplab.inputs/campaigns`` by name."""
    root = resources.files("taplab.inputs") / "campaigns"
    return {Path(p.name).stem: Path(str(p)) for p in root.iterdir() if p.name.endswith(".toml")}


def read(name_or_path: str | Path) -> Campaign:
    """Read and validate a campaign file, or a shipped campaign by name.

    Raises
    ------
    InputError
        An unknown campaign, bad TOML, or a field out of range (named by its dotted path).
    """
    text = str(name_or_path)
    table = shipped()
    path = Path(text)
    if text in table and not path.is_file():
        path = table[text]
    elif not path.is_file():
        raise InputError("CAMPAIGN", text, "a campaign file or the name of a shipped campaign: "
                         + ", ".join(sorted(table)))
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError("<toml>", str(path), f"a valid TOML file ({exc})", str(path)) from None
    if not isinstance(data.get("cells", []), list):
        raise InputError("cells", data["cells"], "an array of tables ([[cells]])", str(path))
    cells = data.get("cells", [])
    for i, c in enumerate(cells):
        if not isinstance(c, dict):
            raise InputError(f"cells[{i}]", c, "a table ([[cells]])", str(path))
        if "overrides" in c:
            raise InputError(f"cells[{i}].overrides", c["overrides"], "no such key (the "
                             "overrides are the cell's 'set' table)", str(path))
        if "set" in c:
            c["overrides"] = c.pop("set")
    try:
        camp = load(Campaign, {**data, "source": str(path)}, "", str(path))
    except InputError as exc:
        # the file says 'set', the dataclass 'overrides'
        raise InputError(exc.field.replace(".overrides", ".set"), exc.value, exc.allowed,
                         exc.source) from None
    for i, c in enumerate(camp.cells):
        try:
            cell_protocol(camp, c)  # every cell's protocol must be valid before anything runs
        except ConfigError as exc:
            raise InputError(f"cells[{i}].protocol", c.protocol, f"a protocol ({exc})",
                             str(path)) from None
    return camp


# -- cost ----------------------------------------------------------------------------------
def planned_particle_steps(proto: Protocol) -> float:
    """Particle-steps of a protocol's taps as planned, before any pack of it has run.

    Each tap is its drive (cycles x steps per period at its stage's modulus and dt) plus the
    relaxation's minimum; a stage that may stop early (a compaction to a target, a rest until
    quiet) counts the taps it cannot do without. A lower bound: taps that relax longer, or
    rests and compactions that run to their cap, cost more (a cell's own records replace this
    estimate as soon as it has one).
    """
    n = proto.scene.cell.count(proto.scene.beads)
    total = 0.0
    for i, st in enumerate(proto.stages):
        if isinstance(st, Prepare) or not isinstance(st, TapStage):
            continue
        dt, nper = stage_timestep(proto, i)
        own = stage_scene(proto, i)
        relax = math.ceil(own.relaxation.min_s / dt)
        per_tap = own.vibration.cycles * nper + relax
        taps = st.taps
        if st.kind == "null" and st.until_quiet is not None:
            taps = min(st.taps, st.until_quiet)
        elif st.kind == "compact" and st.target_phi is not None:
            taps = min(st.taps, st.check_every)
        total += taps * per_tap
    return float(n) * total


def gentle_taps(proto: Protocol) -> int:
    """Taps of the protocol's gentle stages (what the probe ages over)."""
    return sum(st.taps for st in proto.stages
               if isinstance(st, TapStage) and st.kind == "gentle")


def n_particles(proto: Protocol) -> int:
    return proto.scene.cell.count(proto.scene.beads)
