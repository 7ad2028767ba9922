"""Contact statistics of LIGGGHTS contact dumps, snapshot by snapshot (``taplab contacts``).

A :class:`Survey` reads pair or wall dumps (``dump local`` of ``compute pair/gran/local`` or
``wall/gran/local``, any keywords, any column order: :mod:`taplab.workflow.dumps`) and gives
one row of statistics per snapshot (:mod:`taplab.analysis.contacts`). Its rules:

- What each statistic needs is checked before the first row (:data:`NEEDS`), on the
  keywords given and the columns that each file's header shows.
- A wall dump of the same states (``walls``) joins the pair contacts of each snapshot with the
  same time step, so that beads held by a wall are not rattlers.
- An atoms dump (``dump custom`` with ``id`` and ``radius`` or ``diameter``) gives exact radii
  and the particle count; its snapshots are matched to the contacts by time step. A contact
  snapshot without an atoms snapshot at its step takes its radii from the contact data
  (:mod:`taplab.analysis.contact_radii`), with a warning; ``atoms_any_step`` takes the latest
  atoms snapshot instead (for runs whose radii never change).
- The data are checked against what LIGGGHTS writes (:mod:`taplab.analysis.contact_checks`);
  a failed check is an error (a warning with ``checks=False``).
- A file that ends inside a snapshot keeps its complete snapshots, with a warning (an error
  with ``strict=True``).

Every problem is a :class:`~taplab.workflow.errors.DataError` or
:class:`~taplab.workflow.errors.InputError` (exit code 2) that names the file, the snapshot,
the line and the field.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field

import numpy as np
from taplab.analysis import contact_checks as checks
from taplab.analysis import contact_radii as radii
from taplab.analysis.contacts import COULOMB_TOLERANCE, Material, contact_forces, rest_state_stats
from taplab.workflow.dumps import (
    PAIR_KEYWORDS,
    Snapshot,
    TruncatedDumpError,
    iter_custom,
    iter_local,
)
from taplab.workflow.errors import DataError, InputError

#: What each statistic needs: alternative sets of compute keywords ("--atoms": an atoms
#: dump). For walls, R* may also come from contactArea and delta.
NEEDS: dict[str, tuple[tuple[str, ...], ...]] = {
    "mean normal force": (("force_normal",),),
    "coordination and rattlers": (("id", "force_normal"),),
    "fraction at the Coulomb limit": (
        ("force_normal", "history", "delta", "id", "--atoms"),
        ("force_normal", "history", "delta", "pos"),
    ),
    "raw force ratio": (("force_normal", "force_tangential"),),
    "exponential tail of P(f_n)": (("force_normal",),),
}
_WALL_COULOMB = ("force_normal", "history", "delta", "contactArea")

#: Statistics that need R* (through k_t).
_NEED_RADII = ("fraction_at_coulomb_limit", "mean_mobilisation", "median_depth")

#: Warnings of one kind printed per file before they are only counted.
WARN_LIMIT = 3


@dataclass(frozen=True)
class SurveyOptions:
    """What a :class:`Survey` reads and how.

    Parameters
    ----------
    material
        Bead (and wall) material.
    keywords
        Keywords of the pair (or only) compute, any order.
    wall_keywords
        Keywords of the wall compute (default: ``keywords``).
    history_size
        Width of ``history`` (None: inferred from dumps that hold every column).
    kind
        ``"auto"``, ``"pair"`` or ``"wall"``: kind of the FILEs.
    walls
        Wall dumps of the same states as the pair FILEs, matched by time step.
    atoms
        A ``dump custom`` file with ``id`` and ``radius`` (or ``diameter``).
    atoms_any_step
        Use the latest atoms snapshot at or before each contact snapshot (radii constant).
    n_particles
        Number of particles, for the coordination number without an atoms dump.
    tolerance
        Mobilisation tolerance of the Coulomb limit.
    strict
        An incomplete last snapshot is an error instead of a warning.
    checks
        Failed data checks are errors (else warnings).
    """

    material: Material
    keywords: tuple[str, ...] = PAIR_KEYWORDS
    wall_keywords: tuple[str, ...] | None = None
    history_size: int | None = 3
    kind: str = "auto"
    walls: tuple[str, ...] = ()
    atoms: str | None = None
    atoms_any_step: bool = False
    n_particles: int | None = None
    tolerance: float = COULOMB_TOLERANCE
    strict: bool = False
    checks: bool = True


class StepMatcher:
    """The snapshots of one dump, looked up by time step.

    Streams forward and restarts from the top when asked for an earlier step, so it holds at
    most three snapshots (the first, the one before and the current one).
    """

    def __init__(self, path: str, open_stream: Callable[[], Iterator[Snapshot]],
                 on_truncated: Callable[[TruncatedDumpError], None]):
        self.path = path
        self._open = open_stream
        self._on_truncated = on_truncated
        self._it: Iterator[Snapshot] | None = None
        self._cur = self._prev = self._first = None
        self._asked: int | None = None

    def _next(self) -> Snapshot | None:
        assert self._it is not None
        try:
            return next(self._it)
        except StopIteration:
            return None
        except TruncatedDumpError as exc:
            self._on_truncated(exc)
            return None

    def at(self, timestep: int, latest: bool = False) -> Snapshot | None:
        """The snapshot at ``timestep``; with ``latest``, else the last one before it (else
        the first). None if there is none."""
        if self._it is None or (self._asked is not None and timestep < self._asked):
            self._it = self._open()
            self._prev = None
            self._cur = self._first = self._next()
        self._asked = timestep
        while self._cur is not None and self._cur.timestep < timestep:
            self._prev, self._cur = self._cur, self._next()
        if self._cur is not None and self._cur.timestep == timestep:
            return self._cur
        if latest:
            return self._prev if self._prev is not None else self._first
        return None


@dataclass
class FileInfo:
    """What was read of one FILE."""

    path: str
    kind: str = ""
    snapshots: int = 0
    incomplete: dict | None = None
    #: Snapshots in which the cap or rest rule could test E and nu.
    material_checked: int = 0

    def as_dict(self) -> dict:
        return {"path": self.path, "kind": self.kind, "snapshots": self.snapshots,
                "incomplete": self.incomplete, "material_checked": self.material_checked}


@dataclass
class Survey:
    """Per-snapshot statistics of contact dumps; iterate over it for the rows.

    Parameters
    ----------
    files
        Pair or wall dumps (kind from ``options.kind``).
    options
        See :class:`SurveyOptions`.
    warn
        Called with each warning as it arises (they are also kept in ``warnings``).
    """

    files: Sequence[str]
    options: SurveyOptions
    warn: Callable[[str], None] | None = None
    warnings: list[str] = field(default_factory=list)
    infos: list[FileInfo] = field(default_factory=list)
    _counts: dict = field(default_factory=dict)

    # ------------------------------------------------------------------ up front

    def validate(self) -> None:
        """Check every file and what every statistic needs, before the first row.

        Raises
        ------
        InputError, DataError
            A missing file, an atoms dump without id and radius, a dump whose columns do not
            give a statistic (naming the statistic and the keywords it lacks).
        """
        o = self.options
        for keys, kind, flag in ((o.keywords, o.kind, "--columns"),
                                 (self._wall_keywords, "wall", "--wall-columns")):
            if flag == "--wall-columns" and not o.walls:
                continue
            lacking = self._lacking(set(keys) | ({"--atoms"} if o.atoms else set()), kind)
            if lacking:
                raise InputError(flag, ",".join(keys), "the keywords of a compute that holds "
                                 "what the statistics need: " + "; ".join(lacking))
        for path in [*self.files, *o.walls, *([o.atoms] if o.atoms else [])]:
            if not os.path.isfile(path):
                raise InputError("FILE", path, "an existing dump file")
        if o.atoms:
            first = self._peek(iter_custom(o.atoms), o.atoms)
            if first is not None and ("id" not in first or "radius" not in first):
                raise DataError(f"{o.atoms}: snapshot 0, line {first.first_line - 1}: an atoms "
                                "dump needs the columns id and radius (or diameter); found "
                                + " ".join(first.sources))
        kinds = set()
        for path in self.files:
            snap = self._peek(self._local(path, o.keywords, o.kind), path)
            if snap is not None:
                self._require(snap, o.keywords)
                kinds.add(snap.kind)
        for path in o.walls:
            snap = self._peek(self._local(path, self._wall_keywords, "wall"), path)
            if snap is not None:
                self._require(snap, self._wall_keywords)
        if {"pair", "wall"} <= kinds and not o.walls:
            self._warn("mix", "the FILEs hold pair and wall dumps: each is summarised alone; "
                       "--walls FILE joins a wall dump to the pair dumps of the same states")

    @property
    def _wall_keywords(self) -> tuple[str, ...]:
        return self.options.wall_keywords or self.options.keywords

    def _local(self, path: str, keywords, kind: str) -> Iterator[Snapshot]:
        return iter_local(path, keywords, kind, self.options.history_size)

    def _peek(self, stream: Iterator[Snapshot], path: str) -> Snapshot | None:
        """The first snapshot; None if there is none (a cut one is reported when read)."""
        try:
            return next(stream, None)
        except TruncatedDumpError:
            if self.options.strict:
                raise
            return None

    @staticmethod
    def _lacking(have: set[str], kind: str) -> list[str]:
        """What each statistic lacks, given the keywords (and "--atoms") at hand."""
        lacking = []
        for stat, options in NEEDS.items():
            if stat == "fraction at the Coulomb limit" and kind in ("wall", "auto"):
                options = (*options, _WALL_COULOMB)
            if not any(set(o) <= have for o in options):
                best = min(options, key=lambda o: len(set(o) - have))
                lacking.append(f"{stat} needs {' and '.join(sorted(set(best) - have))}")
        return lacking

    def _require(self, snap: Snapshot, keywords: Sequence[str]) -> None:
        have = set(keywords) - set(snap.missing)
        if self.options.atoms:
            have.add("--atoms")
        lacking = self._lacking(have, snap.kind or "pair")
        if not lacking:
            return
        absent = sorted({k for o in NEEDS.values() for s in o for k in s} - set(keywords)
                        - {"--atoms"})
        raise DataError(
            f"{snap.path}: snapshot {snap.index}, line {snap.first_line - 1} (the column "
            f"header): {'; '.join(lacking)}. The compute's keywords given are "
            f"{','.join(keywords)}" + (f", of which {','.join(snap.missing)} are not in "
                                       "this dump" if snap.missing else "")
            + (f"; --columns does not list {', '.join(absent)} (add what the compute has)"
               if absent else "")
            + ("; --atoms FILE gives the radii when pos is not dumped"
               if any(t.startswith("fraction at the Coulomb") for t in lacking) else ""))

    # ------------------------------------------------------------------ rows

    def __iter__(self) -> Iterator[dict]:
        """One row per snapshot of the FILEs, in order: ``file``, ``kind``, ``index`` (per
        file), ``timestep``, the statistics of :meth:`RestStateStats.summary
        <taplab.analysis.contacts.RestStateStats.summary>`, ``radius_source`` (the source of
        most R*: see :mod:`taplab.analysis.contact_radii`), ``radius_sources`` (counts),
        ``n_estimated_radii``, ``material_checked`` (the rules of
        :func:`~taplab.analysis.contact_checks.spring_check` that could test E and nu:
        ``cap``, ``rest``, ``cap+rest`` or ``none``); with walls ``walls_file`` and
        ``walls_index``, with atoms ``atoms_timestep``. ``infos`` and ``warnings`` fill as
        the rows are made."""
        o = self.options
        atoms = (StepMatcher(o.atoms, lambda: iter_custom(o.atoms),
                             lambda e: self._truncated(e, None)) if o.atoms else None)
        walls = [StepMatcher(p, lambda p=p: self._local(p, self._wall_keywords, "wall"),
                             lambda e: self._truncated(e, None)) for p in o.walls]
        for path in self.files:
            info = FileInfo(path)
            self.infos.append(info)
            stream = self._local(path, o.keywords, o.kind)
            while True:
                try:
                    snap = next(stream, None)
                except TruncatedDumpError as exc:
                    self._truncated(exc, info)
                    break
                if snap is None:
                    break
                info.snapshots += 1
                info.kind = info.kind or snap.kind
                row = self._row(snap, info, atoms, walls)
                if row.get("material_checked", "none") != "none":
                    info.material_checked += 1
                yield row
            if info.snapshots and not info.material_checked and o.checks:
                self._warn(("untested", path),
                           f"{path}: no snapshot has {checks.SLIDING_MIN} contacts at the "
                           "Coulomb cap or a share at rest, the two things that can prove "
                           "--youngs-modulus and --poisson wrong: the material given was not "
                           "checked (only the history's direction and the friction were)")

    def _truncated(self, exc: TruncatedDumpError, info: FileInfo | None) -> None:
        if self.options.strict:
            raise exc
        if info is not None:
            info.incomplete = {"snapshot": exc.index, "line": exc.line}
        self._warn(("trunc", exc.path), f"{exc}: this incomplete snapshot is left out, the "
                   f"{exc.index} before it are used (--strict makes it an error)")

    def _warn(self, key, text: str) -> None:
        n = self._counts.get(key, 0) + 1
        self._counts[key] = n
        if n > WARN_LIMIT:
            return
        if n == WARN_LIMIT:
            text += " (further warnings of this kind are not shown)"
        self.warnings.append(text)
        if self.warn is not None:
            self.warn(text)

    def _row(self, snap: Snapshot, info: FileInfo, atoms: StepMatcher | None,
             walls: list[StepMatcher]) -> dict:
        o = self.options
        kind = snap.kind or info.kind or (o.kind if o.kind != "auto" else "")
        pairs = snap if kind != "wall" else None
        wall = snap if kind == "wall" else None
        row: dict = {"file": snap.path, "kind": kind or "pair", "index": snap.index,
                     "timestep": snap.timestep}
        if pairs is not None and walls:
            wall = next((w for m in walls if (w := m.at(snap.timestep)) is not None), None)
            row["walls_file"] = None if wall is None else wall.path
            row["walls_index"] = None if wall is None else wall.index
            if wall is None:
                self._warn(("nowall", snap.path),
                           f"{snap.path}: snapshot {snap.index} (time step {snap.timestep}): no "
                           "wall snapshot at this step in " + ", ".join(o.walls)
                           + ": pair contacts only")
            else:
                row["kind"] = "pair+wall"
        at = None
        if atoms is not None:
            at = atoms.at(snap.timestep, latest=o.atoms_any_step)
            row["atoms_timestep"] = None if at is None else at.timestep
            if at is None:
                self._warn(("noatoms", snap.path),
                           f"{snap.path}: snapshot {snap.index} (time step {snap.timestep}): "
                           f"{o.atoms} has no snapshot at this step: radii from the contact "
                           "data and only touching particles counted (--atoms-any-step takes "
                           "the latest one, if the radii never change)")
            elif at.timestep != snap.timestep:
                self._warn(("oldatoms", snap.path),
                           f"{snap.path}: snapshot {snap.index} (time step {snap.timestep}): "
                           f"radii and particle count from {o.atoms} at time step "
                           f"{at.timestep} (--atoms-any-step)")
        # values that overflow or divide by zero come out inf or NaN, which the checks and
        # the table report; numpy need not warn about them on top
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            row.update(self._state(pairs, wall, at))
        return row

    def _state(self, pairs: Snapshot | None, walls: Snapshot | None, atoms: Snapshot | None
               ) -> dict:
        o = self.options
        lookup = None
        if atoms is not None:
            order = np.argsort(atoms["id"], kind="stable")
            lookup = (atoms["id"][order], np.asarray(atoms["radius"], float)[order])
            for snap, names in ((pairs, ("id_i", "id_j")), (walls, ("id_particle",))):
                if snap is not None:
                    for name in names:
                        _require_ids(snap, name, lookup, atoms)
        wcols = walls.columns if walls is not None and len(walls) else None
        pcols = pairs.columns if pairs is not None and len(pairs) else None
        r_wall = None
        known: dict[int, float] = {}
        if wcols is not None:
            r_wall, _ = radii.wall_radii(wcols, lookup)
            ok = np.isfinite(r_wall)
            known = dict(zip(wcols["id_particle"][ok].tolist(), r_wall[ok].tolist(),
                             strict=True))
        pr = None
        if pcols is not None:
            pr = radii.pair_radii(pcols, pairs.box, pairs.periodic, pairs.triclinic, lookup,
                                  known)
            if pr.n_estimated and pr.several_sizes():
                s = pr.sums[np.isfinite(pr.sums)]
                self._warn(("estimate", pairs.path),
                           f"{pairs.path}: snapshot {pairs.index}: R* of {pr.n_estimated} of "
                           f"{len(pairs)} contacts estimated as (|x_j - x_i| + delta)/4, which "
                           f"is high by up to {100 * pr.bound:.2g} % (k_t by half that) since "
                           f"the radii differ (r_i + r_j from {s.min():.4g} to {s.max():.4g}); "
                           "exact radii: --atoms, or dump contactArea or contactPoint")
        unknown = bool((pr is not None and np.isnan(pr.r_eff).any())
                       or (r_wall is not None and np.isnan(r_wall).any()))
        if unknown:
            first = pairs if pairs is not None else walls
            self._warn(("noradii", first.path),
                       f"{first.path}: snapshot {first.index} (time step {first.timestep}): no "
                       "radii for its contacts (no atoms snapshot at this step, no pos in the "
                       "dump): the Coulomb statistics of this snapshot are left out (nan)")
        forces = contact_forces(o.material, pcols, wcols, wall_radii=r_wall,
                                pair_r_eff=None if pr is None else pr.r_eff)
        problems = []
        tested: set[str] = set()
        for snap, cols, r_eff, slack in (
                (pairs, pcols, None if pr is None else pr.r_eff,
                 pr.bound / 2 if pr is not None and pr.n_estimated else 0.0),
                (walls, wcols, r_wall, 0.0)):
            if cols is None:
                continue
            problems += checks.check_history(snap)
            if not unknown:
                found = checks.spring_check(snap, o.material, r_eff, slack)
                problems += found.problems
                tested.update(found.tested)
        if problems and o.checks:
            raise DataError("\n".join(problems) + "\n(--no-check reports this as a warning)")
        for text in problems:
            self._warn(("check", text.split(":")[0]), text)
        empty = np.empty(0, np.int64)
        pair_ids = (empty, empty) if pcols is None else (pcols["id_i"], pcols["id_j"])
        wall_ids = None if wcols is None else wcols.get("id_particle")
        particle_ids = None if atoms is None else atoms["id"]
        stats = rest_state_stats(forces, pair_ids, wall_ids, particle_ids, o.tolerance)
        out = stats.summary()
        if unknown:
            out.update(dict.fromkeys(_NEED_RADII, float("nan")))
        if o.n_particles is not None and particle_ids is None:
            out["coordination"] = (2 * stats.n_pair_contacts + stats.n_wall_contacts
                                   ) / o.n_particles
            out["n_particles"] = o.n_particles
        counts = {} if pr is None else pr.counts()
        if r_wall is not None:
            counts["walls"] = "atoms" if lookup is not None else (
                "contactArea" if "contact_area" in wcols else "pos")
        out["radius_source"] = ("none" if unknown else "atoms" if lookup is not None else
                                pr.main_source if pr else counts.get("walls", "none"))
        out["radius_sources"] = counts
        out["n_estimated_radii"] = 0 if pr is None else pr.n_estimated
        out["material_checked"] = "+".join(sorted(tested)) or "none"
        return out


def _require_ids(snap: Snapshot, name: str, lookup: tuple[np.ndarray, np.ndarray],
                 atoms: Snapshot) -> None:
    if name not in snap:
        return
    found = radii.lookup(snap[name], *lookup)
    bad = np.flatnonzero(found < 0)
    if len(bad):
        k = int(bad[0])
        raise DataError(
            f"{snap.where(k, name)}: particle {int(snap[name][k])} is not in snapshot "
            f"{atoms.index} (time step {atoms.timestep}) of {atoms.path} ({len(bad)} "
            f"contact{'s' if len(bad) > 1 else ''} of this snapshot name particles that it "
            "lacks: inserted later, or the atoms dump covers a group); give an atoms dump of "
            "every particle at the contacts' time step")
