"""A run directory seen by the renderer: lazy reads, the cell's walls, colour scales.

:class:`RunView` builds on :class:`~taplab.workflow.rundata.RunData`: it reads only the
datasets and the states a scene shows, places the cell walls from the run parameters, and
fixes the colour scales over the whole run (cached in ``RUN/figures/scenes/colour_ranges.json``
against the size and time stamp of ``run.h5``), so that the frames of one run compare.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import scenes as sc
from taplab.analysis import yields
from taplab.analysis.pipeline import readers
from taplab.workflow import store
from taplab.workflow.errors import DataError, InputError
from taplab.workflow.layout import tap_name
from taplab.workflow.rundata import RunData

SCENE_DIR = "scenes"
RANGES_FILE = "colour_ranges.json"

#: Contact analysis outputs that mark slid contacts, looked up in this order. Each is a
#: group per state holding a boolean ``slid`` aligned with ``/states/TTTTTT/pairs`` and,
#: optionally, ``slid_walls`` (the wall contacts) and ``created`` (pairs then walls), as
#: ``taplab analyze`` writes them under /analysis/yields.
SLID_GROUPS: tuple[str, ...] = ("analysis/yields/{tap}",)


#: Percentile of each state's values that sets the top of a colour scale (the largest over
#: the states counts). Not the maximum: rattlers of a tap move by ~10 x the median (seen on
#: the shipped ``tiny`` protocol) and a few contacts carry far more than the exponential
#: tail, which would leave every other arrow or tube invisible.
SCALE_PERCENTILE: dict[str, float] = {"force": 99.0, "speed": 99.0, "displacement": 95.0}


class RunView:
    """Read access to one run directory for rendering.

    Parameters
    ----------
    root
        The run directory.

    Raises
    ------
    InputError
        When the directory holds no ``run.h5`` (and no segments to rebuild it from).
    """

    def __init__(self, root: str | Path):
        self.data = RunData(root)
        self.root = self.data.root
        self.layout = self.data.layout
        self._box: sc.Box | None = None
        self._yields: dict[int, Any] = {}
        if not self.data.has_h5:
            raise InputError("RUN", str(self.root), "a run directory holding run.h5")

    def close(self) -> None:
        self.data.close()

    def __enter__(self) -> RunView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def params(self) -> dict:
        return self.data.params

    @property
    def scene_dir(self) -> Path:
        return self.layout.figures / SCENE_DIR

    # -- states --------------------------------------------------------------------------
    def taps(self) -> list[int]:
        """Tap numbers of the kept rest states, ascending."""
        return self.data.kept_taps()

    def check_tap(self, tap: int, field: str = "--tap") -> int:
        taps = self.taps()
        if tap not in taps:
            raise InputError(field, tap, f"one of the kept states {span(taps)}",
                             source=str(self.layout.h5))
        return tap

    def read(self, tap: int, group: str, name: str) -> np.ndarray:
        """One dataset of one state, e.g. ``read(10, "particles", "position")``."""
        return self.data.state(tap).read(f"{group}/{name}")

    def stage_of(self, tap: int) -> str:
        """Name of the protocol stage that produced state ``tap`` (attribute ``stage``)."""
        return self.data.state(tap).stage

    def state_tap(self, tap: int) -> int:
        """The ``tap`` attribute of the state kept as ``tap``."""
        return self.data.state(tap).tap

    def has(self, tap: int, group: str, name: str) -> bool:
        return f"{group}/{name}" in self.data.state(tap)

    def box(self) -> sc.Box:
        """Cell walls, fixed for the run: from the run parameters, placed on the first state."""
        if self._box is None:
            taps = self.taps()
            if not taps:
                raise DataError(f"{self.layout.h5}: no kept state under /states")
            pos = self.read(taps[0], "particles", "position")
            rad = self.read(taps[0], "particles", "radius")
            self._box = cell_box(self.data, pos, rad)
        return self._box

    def slid(self, tap: int, n_pairs: int) -> np.ndarray | None:
        """The ``slid`` mask of the pair contacts of state ``tap`` stored under /analysis."""
        found = self.stored_events(tap, n_pairs, 0)
        return None if found is None else found[0][:n_pairs]

    def stored_events(self, tap: int, n_pairs: int, n_walls: int
                      ) -> tuple[np.ndarray, np.ndarray | None] | None:
        """Slid and created masks (pairs then walls) of state ``tap`` from /analysis, if any.

        Wall contacts without a stored mask count as not slid; ``created`` is None when the
        analysis did not store it.
        """
        for pattern in SLID_GROUPS:
            key = pattern.format(tap=tap_name(tap))
            grp = self.data.group(key)
            if grp is None or grp.get("slid") is None:
                continue
            slid = np.asarray(grp.read("slid"), dtype=bool)
            if slid.shape != (n_pairs,):
                raise DataError(f"{self.layout.h5}: {key}/slid has shape {slid.shape}, state "
                                f"{tap_name(tap)} has {n_pairs} pairs")
            walls = np.zeros(n_walls, bool)
            sw_ = grp.get("slid_walls")
            if n_walls and sw_ is not None:
                sw = np.asarray(sw_, dtype=bool)
                if sw.shape == (n_walls,):
                    walls = sw
            created = None
            cr_ = grp.get("created")
            if cr_ is not None:
                cr_ = np.asarray(cr_, dtype=bool)
                if cr_.shape == (n_pairs + n_walls,):
                    created = cr_
                elif cr_.shape == (n_pairs,):
                    created = np.concatenate([cr_, np.zeros(n_walls, bool)])
            return np.concatenate([slid, walls]), created
        return None

    def yields(self, tap: int) -> tuple[int, Any]:
        """Contacts lost, created and slid between the previous kept state and ``tap``.

        Detected here with :func:`taplab.analysis.yields.detect_yields` (the same test as
        ``taplab analyze``) when /analysis holds no mask; the material comes from the run
        parameters. Returns the previous state's tap and the events.
        """
        if tap in self._yields:
            return self._yields[tap]
        since = previous(self, tap)
        material = readers.material(self.data)
        before = readers.contact_state(self.data.state(since))
        after = readers.contact_state(self.data.state(tap))
        need = {"history", "overlap", "force_normal", "id_mesh", "id_particle"}
        if not (before.walls and after.walls and need <= set(before.walls)
                and need <= set(after.walls)):
            # Wall contacts without a tangential spring cannot be tested: pairs only.
            before.walls = after.walls = None
        box = self.box()
        periodic = periodic_axes(box)
        if before.box is None and periodic:
            bounds = np.array([[box.lo[a], box.hi[a]] for a in range(3)])
            for a in {0, 1, 2} - set(periodic):
                bounds[a] = (-np.inf, np.inf)  # walled: no wrap along this axis
            before.box = after.box = bounds
        self._yields[tap] = (since, yields.detect_yields(before, after, material))
        return self._yields[tap]


def cell_box(run: RunData, position: np.ndarray, radius: np.ndarray) -> sc.Box:
    """Walls of the simulated window from the run parameters and one state.

    The window's lateral size and height and the walls are those the run parameters record
    (:meth:`~taplab.workflow.rundata.RunData.window_size`, ``fill_height``, ``walls``);
    whether the window starts at 0 or is centred on 0 is read from where the beads are.
    Unknown sizes fall back to the beads' bounding box.
    """
    tight = sc.Box.around(position, radius)
    lo = list(tight.lo)
    hi = list(tight.hi)
    for axis, size in enumerate(run.window_size()):
        if not size:
            continue
        centred = float(np.min(position[:, axis])) < -0.01 * size
        lo[axis], hi[axis] = (-size / 2, size / 2) if centred else (0.0, size)
    height = run.fill_height()
    if height:
        lo[2] = min(lo[2], 0.0)
        hi[2] = max(hi[2], lo[2] + height)
    names = tuple(w for w in run.walls() if w in sc.WALL_NAMES)
    return sc.Box(tuple(lo), tuple(hi), names)


def span(taps: Sequence[int]) -> str:
    """A short text of the kept taps for messages: all of them, or the first and last few."""
    if not taps:
        return "(none)"
    if len(taps) <= 8:
        return ", ".join(map(str, taps))
    return f"{', '.join(map(str, taps[:4]))}, ..., {', '.join(map(str, taps[-3:]))}"


def pair_index(ids: np.ndarray, id_i: np.ndarray, id_j: np.ndarray) -> tuple[np.ndarray, ...]:
    """Rows of the beads of each contact in the particle table, -1 where absent."""
    order = np.argsort(ids)
    sorted_ids = ids[order]
    out = []
    for q in (id_i, id_j):
        k = np.clip(np.searchsorted(sorted_ids, q), 0, len(ids) - 1)
        ok = sorted_ids[k] == q
        out.append(np.where(ok, order[k], -1))
    return out[0], out[1]


def displacement(run: RunView, tap: int, since: int, affine: bool = False) -> np.ndarray:
    """Displacement (n, 3) in m of the beads of state ``tap`` since state ``since``.

    Beads are matched by id; a bead absent from ``since`` gets zero. Along a periodic axis a
    jump larger than half the window is a wrap, not a motion, and is folded back.
    """
    ids = run.read(tap, "particles", "id")
    pos = run.read(tap, "particles", "position")
    ids0 = run.read(since, "particles", "id")
    pos0 = run.read(since, "particles", "position")
    order = np.argsort(ids0)
    k = np.clip(np.searchsorted(ids0[order], ids), 0, len(ids0) - 1)
    found = ids0[order][k] == ids
    u = np.zeros_like(pos)
    u[found] = pos[found] - pos0[order][k][found]
    box = run.box()
    for axis in periodic_axes(box):
        length = box.hi[axis] - box.lo[axis]
        u[:, axis] -= length * np.round(u[:, axis] / length)
    if not affine:
        u[found] = sc.remove_affine(pos[found], u[found])
    return u


#: The datasets a state's pair contacts need to be drawn (a state may be kept without them).
CONTACT_DATASETS = ("id_i", "id_j", "pos_i", "pos_j", "force_normal")


def has_contacts(run: RunView, tap: int) -> bool:
    """Whether state ``tap`` was kept with its pair contacts (see :data:`CONTACT_DATASETS`)."""
    return all(run.has(tap, "pairs", name) for name in CONTACT_DATASETS)


def contact_segments(run: RunView, tap: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Particle-particle and particle-wall contacts as segments with |f_n| (N)."""
    p0 = run.read(tap, "pairs", "pos_i")
    p1 = run.read(tap, "pairs", "pos_j")
    fn = np.linalg.norm(run.read(tap, "pairs", "force_normal"), axis=1)
    if run.has(tap, "walls", "pos_contact"):
        w0 = run.read(tap, "walls", "pos_particle")
        w1 = run.read(tap, "walls", "pos_contact")
        wf = np.linalg.norm(run.read(tap, "walls", "force_normal"), axis=1)
        p0, p1, fn = np.concatenate([p0, w0]), np.concatenate([p1, w1]), np.concatenate([fn, wf])
    p0, p1 = p0.reshape(-1, 3), p1.reshape(-1, 3)
    # LIGGGHTS reports the far bead of a contact across a periodic side at its wrapped
    # position: take the nearest image so that the tube joins the two touching surfaces.
    box = run.box()
    branch = p1 - p0
    for axis in periodic_axes(box):
        length = box.hi[axis] - box.lo[axis]
        branch[:, axis] -= length * np.round(branch[:, axis] / length)
    return p0, p0 + branch, fn


def periodic_axes(box: sc.Box) -> list[int]:
    """Lateral axes without walls: the window is periodic along them."""
    return [a for a, wall in ((0, "x_lo"), (1, "y_lo")) if wall not in box.walls]


def previous(run: RunView, tap: int) -> int:
    """The kept state before ``tap`` (refused for the first one)."""
    taps = run.taps()
    i = taps.index(tap)
    if i == 0:
        raise InputError("--tap", tap, f"a kept state after the first one ({taps[0]}): this "
                                       "scene compares a state with the one before it "
                                       "(displacements also take --since)")
    return taps[i - 1]


def colour_ranges(run: RunView, key: str, taps: Sequence[int] | None = None,
                  affine: bool = False, stage: str | None = None) -> dict[str, float]:
    """Colour scale of ``key`` over kept states: all of them, those of one ``stage``, or ``taps``.

    ``key`` is ``"force"`` (hi = largest :data:`SCALE_PERCENTILE` of |f_n| over the states,
    mean = mean |f_n|), ``"speed"``, ``"displacement"`` (between consecutive states) or a
    bead field with a fixed scale. Values above the top saturate. Run-wide and stage-wide
    values are cached in ``figures/scenes/colour_ranges.json``.
    """
    if key == "coordination":  # a bead has at most 12 touching equal neighbours
        return {"lo": 0.0, "hi": 12.0}
    if key == "z":
        b = run.box()
        return {"lo": b.lo[2], "hi": b.hi[2]}
    if key == "radius":
        r = run.read(run.taps()[0], "particles", "radius")
        return {"lo": float(r.min()), "hi": float(r.max())}
    all_taps = run.taps()
    cache_key = f"{key}{'_lab' if affine else ''}"
    if stage is not None and taps is None:
        taps = [t for t in all_taps if run.stage_of(t) == stage]
        cache_key += f"@{stage}"
        cacheable = True
    else:
        cacheable = taps is None
    use = list(all_taps if taps is None else taps)
    st = run.layout.h5.stat()
    stamp = f"{st.st_size}:{st.st_mtime_ns}"
    cache_path = run.scene_dir / RANGES_FILE
    cache: dict[str, Any] = {}
    if cacheable and cache_path.is_file():
        try:
            cache = store.read_json(cache_path)
        except ValueError:
            cache = {}
        if cache.get("run_h5") == stamp and cache_key in cache:
            return cache[cache_key]
    hi, total, count = 0.0, 0.0, 0
    for tap in use:
        if key == "force":
            if not has_contacts(run, tap):
                continue  # a state kept without its contacts (keep_contacts) has no forces
            fn = contact_segments(run, tap)[2]
            if len(fn):
                hi = max(hi, float(np.percentile(fn, SCALE_PERCENTILE["force"])))
                total += float(fn.sum())
                count += len(fn)
        elif key == "speed":
            v = np.linalg.norm(run.read(tap, "particles", "velocity"), axis=1)
            hi = max(hi, float(np.percentile(v, SCALE_PERCENTILE["speed"])))
        elif key == "displacement":
            i = all_taps.index(tap)
            if i == 0:
                continue
            u = np.linalg.norm(displacement(run, tap, all_taps[i - 1], affine), axis=1)
            hi = max(hi, float(np.percentile(u, SCALE_PERCENTILE["displacement"])))
        else:
            raise InputError("--field", key, f"one of {', '.join(sc.BEAD_FIELDS)}")
    out = {"lo": 0.0, "hi": hi if hi > 0 else 1.0}
    if key == "force":
        out["mean"] = total / count if count else 0.0
    if cacheable:
        cache = {k: v for k, v in cache.items() if cache.get("run_h5") == stamp}
        cache.update({"run_h5": stamp, cache_key: out})
        store.write_json_atomic(cache_path, cache)
    return out
