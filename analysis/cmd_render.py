"""``taplab render RUN``: off-screen pictures, movies and VTK files of the kept rest states.

The glue between a run directory (layout in :mod:`taplab.workflow.layout`) and the scenes of
:mod:`taplab.analysis.scenes`: it opens ``run.h5`` lazily and reads only the datasets and the
states a scene shows, fixes the colour scales over the whole run (cached in
``RUN/figures/scenes/colour_ranges.json`` against the size and time stamp of ``run.h5``), and
writes PNG, GIF/MP4 or VTK files.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from taplab.analysis import scenes as sc
from taplab.workflow import store
from taplab.workflow.errors import ConfigError, DataError, InputError
from taplab.workflow.layout import RunLayout

SCENE_DIR = "scenes"
RANGES_FILE = "colour_ranges.json"

#: Contact analysis outputs that mark slid contacts, looked up in this order. Each is a
#: group per state holding a boolean ``slid`` aligned with ``/states/TTTTTT/pairs`` and,
#: optionally, ``slid_walls`` (the wall contacts) and ``created`` (pairs then walls), as
#: ``taplab analyze`` writes them under /analysis/yields.
SLID_GROUPS: tuple[str, ...] = ("analysis/yields/{tap:06d}",)


#: Percentile of each state's values that sets the top of a colour scale (the largest over
#: the states counts). Not the maximum: rattlers of a tap move by ~10 x the median (seen on
#: the shipped ``tiny`` protocol) and a few contacts carry far more than the exponential
#: tail, which would leave every other arrow or tube invisible.
SCALE_PERCENTILE: dict[str, float] = {"force": 99.0, "speed": 99.0, "displacement": 95.0}


@dataclass
class RunView:
    """Lazy read access to one run directory for rendering.

    Parameters
    ----------
    root
        The run directory.
    """

    root: Path
    _h5: Any = field(default=None, repr=False)
    _params: dict | None = field(default=None, repr=False)
    _box: sc.Box | None = field(default=None, repr=False)
    _yields: dict[int, Any] = field(default_factory=dict, repr=False)
    _taps: list[int] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        self.root = Path(self.root)
        self.layout = RunLayout(self.root)
        if not self.layout.h5.is_file():
            raise InputError("RUN", str(self.root), "a run directory holding run.h5")

    # -- files ---------------------------------------------------------------------------
    @property
    def h5(self) -> Any:
        if self._h5 is None:
            import h5py

            try:
                self._h5 = h5py.File(self.layout.h5, "r")
            except OSError as exc:
                raise DataError(f"{self.layout.h5}: not a readable HDF5 file ({exc})") from exc
        return self._h5

    def close(self) -> None:
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None
            self._taps = None

    def __enter__(self) -> RunView:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def params(self) -> dict:
        if self._params is None:
            self._params = store.read_json(self.layout.params) if self.layout.params.is_file() \
                else {}
        return self._params

    @property
    def scene_dir(self) -> Path:
        return self.layout.figures / SCENE_DIR

    # -- states --------------------------------------------------------------------------
    def taps(self) -> list[int]:
        """Tap numbers of the kept rest states, ascending."""
        if self._taps is None:
            states = self.h5.get("states")
            self._taps = [] if states is None else sorted(int(k) for k in states if k.isdigit())
        return list(self._taps)

    def check_tap(self, tap: int, field: str = "--tap") -> int:
        taps = self.taps()
        if tap not in taps:
            raise InputError(field, tap, f"one of the kept states {_span(taps)}",
                             source=str(self.layout.h5))
        return tap

    def read(self, tap: int, group: str, name: str) -> np.ndarray:
        """One dataset of one state, e.g. ``read(10, "particles", "position")``."""
        key = f"states/{tap:06d}/{group}/{name}"
        try:
            ds = self.h5[key]
        except KeyError:
            raise DataError(f"{self.layout.h5}: state {tap:06d} has no dataset {group}/{name}"
                            ) from None
        return ds[()]

    def stage_of(self, tap: int) -> str:
        """Name of the protocol stage that produced state ``tap`` (attribute ``stage``)."""
        value = self.h5[f"states/{tap:06d}"].attrs.get("stage", "")
        return value.decode() if isinstance(value, bytes) else str(value)

    def has(self, tap: int, group: str, name: str) -> bool:
        return f"states/{tap:06d}/{group}/{name}" in self.h5

    def box(self) -> sc.Box:
        """Cell walls, fixed for the run: from params.json, placed on the first kept state."""
        if self._box is None:
            taps = self.taps()
            if not taps:
                raise DataError(f"{self.layout.h5}: no kept state under /states")
            pos = self.read(taps[0], "particles", "position")
            rad = self.read(taps[0], "particles", "radius")
            self._box = cell_box(self.params.get("scene", {}).get("cell", {}), pos, rad)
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
            key = pattern.format(tap=tap)
            grp = self.h5.get(key)
            if grp is None or not hasattr(grp, "get") or grp.get("slid") is None:
                continue
            slid = np.asarray(grp["slid"][()], dtype=bool)
            if slid.shape != (n_pairs,):
                raise DataError(f"{self.layout.h5}: {key}/slid has shape {slid.shape}, state "
                                f"{tap:06d} has {n_pairs} pairs")
            walls = np.zeros(n_walls, bool)
            if n_walls and grp.get("slid_walls") is not None:
                sw = np.asarray(grp["slid_walls"][()], dtype=bool)
                if sw.shape == (n_walls,):
                    walls = sw
            created = None
            if grp.get("created") is not None:
                cr_ = np.asarray(grp["created"][()], dtype=bool)
                if cr_.shape == (n_pairs + n_walls,):
                    created = cr_
                elif cr_.shape == (n_pairs,):
                    created = np.concatenate([cr_, np.zeros(n_walls, bool)])
            return np.concatenate([slid, walls]), created
        return None

    def yields(self, tap: int) -> tuple[int, Any]:
        """Contacts lost, created and slid between the previous kept state and ``tap``.

        Detected here with :func:`taplab.analysis.yields.detect_yields` (the same test as
        ``taplab analyze``) when /analysis holds no mask; the material comes from
        ``params["scene"]["beads"]``. Returns the previous state's tap and the events.
        """
        if tap in self._yields:
            return self._yields[tap]
        from taplab.analysis import yields
        from taplab.analysis.contacts import Material

        since = _previous(self, tap)
        beads = self.params.get("scene", {}).get("beads", {})
        try:
            material = Material(float(beads["youngs_modulus_pa"]),
                                float(beads["poisson_ratio"]), float(beads["friction"]))
        except KeyError as exc:
            raise DataError(f"{self.layout.params}: scene.beads lacks {exc.args[0]}, needed to "
                            "tell slid contacts") from None
        before = yields.from_h5(self.h5[f"states/{since:06d}"])
        after = yields.from_h5(self.h5[f"states/{tap:06d}"])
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


def _span(taps: Sequence[int]) -> str:
    if not taps:
        return "(none)"
    if len(taps) <= 8:
        return ", ".join(map(str, taps))
    return f"{', '.join(map(str, taps[:4]))}, ..., {', '.join(map(str, taps[-3:]))}"


def cell_box(cell: dict, position: np.ndarray, radius: np.ndarray) -> sc.Box:
    """Walls of the simulated window from ``params["scene"]["cell"]`` and one state.

    The window's lateral size comes from ``window_x_m`` / ``window_y_m`` and its height from
    ``fill_height_m``; whether the window starts at 0 or is centred on 0 is read from where
    the beads are. Missing keys fall back to the beads' bounding box.
    """
    tight = sc.Box.around(position, radius)
    lo = list(tight.lo)
    hi = list(tight.hi)
    for axis, key in ((0, "window_x_m"), (1, "window_y_m")):
        size = cell.get(key)
        if not size:
            continue
        size = float(size)
        centred = float(np.min(position[:, axis])) < -0.01 * size
        lo[axis], hi[axis] = (-size / 2, size / 2) if centred else (0.0, size)
    height = cell.get("fill_height_m")
    if height:
        lo[2] = min(lo[2], 0.0)
        hi[2] = max(hi[2], lo[2] + float(height))
    walls = cell.get("walls")
    names = tuple(w for w in walls if w in sc.WALL_NAMES) if walls is not None else sc.WALL_NAMES
    return sc.Box(tuple(lo), tuple(hi), names)


# ------------------------------------------------------------------------ frames and scales


def _pair_index(ids: np.ndarray, id_i: np.ndarray, id_j: np.ndarray) -> tuple[np.ndarray, ...]:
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


def _contacts(run: RunView, tap: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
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


def _previous(run: RunView, tap: int) -> int:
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
            fn = _contacts(run, tap)[2]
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


@dataclass
class RenderOptions:
    """What to draw, independent of the tap; mirrors the command-line options."""

    scene: str = "pile"
    field: str = "coordination"
    clip_axis: str | None = "y"
    clip_at: float = 0.5
    clip_keep: str = "above"
    bead_style: str = "auto"
    min_force: float = 1.0
    since: int | None = None
    lab_frame: bool = False
    scale_over: str = "run"
    size: tuple[int, int] = (800, 800)

    def validate(self) -> None:
        if self.scene not in sc.SCENES:
            raise InputError("--scene", self.scene, f"one of {', '.join(sc.SCENES)}")
        if self.field not in sc.BEAD_FIELDS:
            raise InputError("--field", self.field, f"one of {', '.join(sc.BEAD_FIELDS)}")
        if self.clip_axis not in (None, "x", "y", "z"):
            raise InputError("--clip", self.clip_axis, "one of x, y, z, none")
        if not 0.0 <= self.clip_at <= 1.0:
            raise InputError("--clip-at", self.clip_at, "a fraction of the cell in [0, 1]")
        if self.min_force < 0:
            raise InputError("--min-force", self.min_force, ">= 0 (a multiple of mean |f_n|)")
        if self.scale_over not in ("run", "stage", "shown"):
            raise InputError("--scale", self.scale_over, "one of run, stage, shown")
        if min(self.size) < 16 or max(self.size) > 8192:
            raise InputError("--size", "x".join(map(str, self.size)),
                             "WIDTHxHEIGHT with 16 <= each <= 8192 pixels")


def prepare(run: RunView, tap: int, opts: RenderOptions,
            shown: Sequence[int] | None = None) -> tuple[sc.Frame, sc.SceneSpec]:
    """Read what scene ``opts.scene`` needs of state ``tap`` and fix its spec.

    Parameters
    ----------
    run
        The run.
    tap
        A kept state.
    opts
        Scene options.
    shown
        All the taps of a movie, for ``--scale shown``.
    """
    opts.validate()
    run.check_tap(tap)
    box = run.box()
    clip = None
    if opts.clip_axis is not None:
        a = "xyz".index(opts.clip_axis)
        clip = sc.Clip(opts.clip_axis, box.lo[a] + opts.clip_at * (box.hi[a] - box.lo[a]),
                       opts.clip_keep)
    over = None if opts.scale_over in ("run", "stage") else list(shown or [tap])
    stage = run.stage_of(tap) if opts.scale_over == "stage" else None
    pos = run.read(tap, "particles", "position")
    rad = run.read(tap, "particles", "radius")
    frame = sc.Frame(pos, rad)
    spec = sc.SceneSpec(opts.scene, box, clip=clip, bead_style=opts.bead_style)
    n_state = run.h5[f"states/{tap:06d}"].attrs.get("tap", tap)
    frame.title = f"{opts.scene}, state after tap {int(n_state)}"

    if opts.scene == "pile":
        fld = opts.field
        label, units = sc.BEAD_FIELDS[fld]
        if fld == "coordination":
            ids = run.read(tap, "particles", "id")
            ii, jj = _pair_index(ids, run.read(tap, "pairs", "id_i"),
                                 run.read(tap, "pairs", "id_j"))
            ok = (ii >= 0) & (jj >= 0)
            values = sc.coordination(len(pos), ii[ok], jj[ok])
        elif fld == "z":
            values = pos[:, 2]
        elif fld == "radius":
            values = rad
        elif fld == "speed":
            values = np.linalg.norm(run.read(tap, "particles", "velocity"), axis=1)
        else:
            since = opts.since if opts.since is not None else _previous(run, tap)
            run.check_tap(since, "--since")
            values = np.linalg.norm(displacement(run, tap, since, opts.lab_frame), axis=1)
        rng = colour_ranges(run, fld, over, opts.lab_frame, stage)
        frame.bead_field = values
        spec.colour = sc.ColourRange(rng["lo"], rng["hi"], label, units)
    elif opts.scene in ("forces", "sliding"):
        p0, p1, fn = _contacts(run, tap)
        frame.seg_i, frame.seg_j, frame.force_n = p0, p1, fn
        if opts.scene == "forces":
            rng = colour_ranges(run, "force", over, stage=stage)
            spec.colour = sc.ColourRange(0.0, rng["hi"], "normal force f_n", "N")
            spec.min_force = opts.min_force * rng["mean"]
            frame.notes.append(f"tubes: f_n >= {opts.min_force:g} x the run's mean f_n "
                               f"({spec.min_force:.3g} N)")
        else:
            n_pairs = len(run.read(tap, "pairs", "id_i"))
            stored = run.stored_events(tap, n_pairs, len(fn) - n_pairs)
            if stored is not None:
                frame.slid, frame.created = stored
                source = "contact analysis in run.h5"
            else:
                since, ev = run.yields(tap)
                if len(ev.slid) not in (n_pairs, len(fn)):
                    raise DataError(f"{run.layout.h5}: state {tap:06d} has {len(fn)} contacts, "
                                    f"the yield detection {len(ev.slid)}")
                pad = np.zeros(len(fn) - len(ev.slid), bool)  # untested wall contacts
                frame.slid = np.concatenate([ev.slid, pad])
                frame.created = np.concatenate([ev.created, pad])
                source = f"detected against state {since}"
                if len(pad):
                    source += " (pairs only)"
            n = len(fn)
            frame.notes.append(f"slid: {int(frame.slid.sum())} of {n} contacts "
                               f"({100.0 * frame.slid.mean() if n else 0.0:.2f} %), {source}")
            if frame.created is not None:
                frame.notes.append(f"new: {int(frame.created.sum())} contacts")
    else:
        since = opts.since if opts.since is not None else _previous(run, tap)
        run.check_tap(since, "--since")
        frame.displacement = displacement(run, tap, since, opts.lab_frame)
        rng = colour_ranges(run, "displacement", over, opts.lab_frame, stage)
        spec.colour = sc.ColourRange(0.0, rng["hi"], "displacement |u|", "m")
        frame.notes.append(f"displacement since state {since}"
                           + ("" if opts.lab_frame else ", affine part removed"))
    return frame, spec


def render_tap(run: RunView, tap: int, opts: RenderOptions, out: Path) -> dict[str, float]:
    """Render one kept state of ``run`` to the PNG file ``out``."""
    frame, spec = prepare(run, tap, opts)
    return sc.render_png(frame, spec, out, opts.size)


def default_png(run: RunView, tap: int, opts: RenderOptions) -> Path:
    """``RUN/figures/scenes/<scene>[_<field>]_TTTTTT.png``."""
    name = opts.scene + (f"_{opts.field}" if opts.scene == "pile" else "")
    return run.scene_dir / f"{name}_{tap:06d}.png"


def export_vtk(run: RunView, taps: Sequence[int], outdir: Path) -> list[Path]:
    """Write beads (.vtu), contacts (.vtp), walls and .pvd series for ``taps`` into ``outdir``."""
    from taplab.analysis import vtk_export as vx

    outdir.mkdir(parents=True, exist_ok=True)
    written = [vx.write_box_vtp(outdir / "cell.vtp", run.box().bounds)]
    beads, contacts = [], []
    for tap in taps:
        run.check_tap(tap)
        pos = run.read(tap, "particles", "position")
        ids = run.read(tap, "particles", "id")
        data: dict[str, np.ndarray] = {"id": ids}
        if run.has(tap, "particles", "velocity"):
            data["velocity"] = run.read(tap, "particles", "velocity")
        id_i, id_j = run.read(tap, "pairs", "id_i"), run.read(tap, "pairs", "id_j")
        ii, jj = _pair_index(ids, id_i, id_j)
        ok = (ii >= 0) & (jj >= 0)
        data["coordination"] = sc.coordination(len(pos), ii[ok], jj[ok])
        bname = f"beads_{tap:06d}.vtu"
        written.append(vx.write_beads_vtu(outdir / bname, pos,
                                          run.read(tap, "particles", "radius"), data))
        # Pairs then wall contacts, far ends at their nearest periodic image, as drawn.
        p0, p1, fmag = _contacts(run, tap)
        n_pairs = len(id_i)
        fvec = [run.read(tap, "pairs", "force_normal").reshape(-1, 3)]
        if len(fmag) > n_pairs:
            fvec.append(run.read(tap, "walls", "force_normal").reshape(-1, 3))
        cdata: dict[str, np.ndarray] = {
            "force_normal": np.concatenate(fvec), "force_normal_magnitude": fmag,
            "wall": np.arange(len(fmag)) >= n_pairs}
        stored = run.stored_events(tap, n_pairs, len(fmag) - n_pairs)
        if stored is not None:
            cdata["slid"] = stored[0]
            if stored[1] is not None:
                cdata["created"] = stored[1]
        cname = f"contacts_{tap:06d}.vtp"
        written.append(vx.write_contacts_vtp(outdir / cname, p0, p1, cdata))
        beads.append((float(tap), bname))
        contacts.append((float(tap), cname))
    written.append(vx.write_pvd(outdir / "beads.pvd", beads))
    written.append(vx.write_pvd(outdir / "contacts.pvd", contacts))
    written.append(vx.write_units(outdir))
    return written


def render_movie(run: RunView, taps: Sequence[int], opts: RenderOptions, out: Path,
                 fps: float = 5.0) -> int:
    """Render ``taps`` into one GIF (Pillow) or MP4 (ffmpeg); returns the frame count."""
    taps = list(taps)
    kept = run.taps()
    needs_previous = opts.scene in ("displacement", "sliding") or (
        opts.scene == "pile" and opts.field == "displacement")
    if needs_previous and opts.since is None and taps and taps[0] == kept[0]:
        taps = taps[1:]  # the first kept state has nothing before it to compare with
    if not taps:
        raise InputError("--taps", "", f"at least one kept state after the first for a "
                         f"{opts.scene} movie")

    def frames() -> Iterator[np.ndarray]:
        for tap in taps:
            frame, spec = prepare(run, tap, opts, shown=taps)
            yield sc.render_image(frame, spec, opts.size)

    if out.suffix.lower() == ".gif":
        return sc.write_gif(frames(), out, fps)
    try:
        return sc.write_mp4(frames(), out, fps)
    except FileNotFoundError as exc:
        raise InputError("--movie", str(out), f"a .gif file ({exc})") from None


# ------------------------------------------------------------------------ command line


def _tap_range(text: str, kept: Sequence[int]) -> list[int]:
    """``A:B`` (inclusive, kept states only), ``A:B:K`` (every K-th kept state) or ``all``."""
    if text == "all":
        return list(kept)
    parts = text.split(":")
    try:
        nums = [int(p) if p else None for p in parts]
    except ValueError:
        raise InputError("--taps", text, "A:B or A:B:K with integers, or all") from None
    if len(nums) not in (2, 3):
        raise InputError("--taps", text, "A:B or A:B:K with integers, or all")
    a = nums[0] if nums[0] is not None else min(kept, default=0)
    b = nums[1] if nums[1] is not None else max(kept, default=0)
    step = nums[2] if len(nums) == 3 and nums[2] is not None else 1
    if step < 1:
        raise InputError("--taps", text, "a step K >= 1")
    chosen = [t for t in kept if a <= t <= b][::step]
    if not chosen:
        raise InputError("--taps", text, f"a range holding kept states {_span(kept)}")
    return chosen


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 800x800, got {text!r}") from None
    return w, h


def register(subparsers: Any) -> None:
    """Add ``taplab render`` to the command line."""
    p = subparsers.add_parser(
        "render", help="render kept rest states off-screen (PNG, GIF/MP4 movie, VTK files)",
        description=(
            "Render a kept rest state of a run off-screen (no display needed): beads coloured "
            "by a field, the force network as tubes whose width follows |f_n|, the contacts "
            "that slid in that tap, or displacement arrows since the previous kept state. "
            "Colour scales are fixed over the whole run so that frames compare."),
    )
    p.add_argument("run", type=Path, metavar="RUN", help="run directory (holds run.h5)")
    p.add_argument("--tap", type=int, default=None,
                   help="kept state to render (tap number; default: the last kept state)")
    p.add_argument("--scene", choices=sc.SCENES, default="pile",
                   help="pile: beads coloured by --field; forces: force-network tubes; "
                        "sliding: contacts that slid or formed in that tap (from "
                        "`taplab analyze`, else detected here against the previous kept "
                        "state); "
                        "displacement: arrows since the previous kept state (default: pile)")
    p.add_argument("--field", choices=tuple(sc.BEAD_FIELDS), default="coordination",
                   help="bead colour of the pile scene (default: coordination)")
    p.add_argument("--out", type=Path, default=None,
                   help="PNG file to write (default: RUN/figures/scenes/<scene>_<tap>.png)")
    p.add_argument("--movie", type=Path, default=None, metavar="FILE.gif",
                   help="write a movie over --taps instead of one PNG (.gif with Pillow; "
                        ".mp4 needs ffmpeg on the PATH)")
    p.add_argument("--taps", default=None, metavar="A:B[:K]",
                   help="kept states of the movie or of the VTK export, inclusive, every "
                        "K-th, or 'all' (movie default: all; VTK default: --tap)")
    p.add_argument("--fps", type=float, default=5.0, help="movie frames per second (default 5)")
    p.add_argument("--vtk", type=Path, default=None, metavar="DIR",
                   help="also write .vtu beads, .vtp contacts (pairs and wall contacts), the "
                        "cell walls and .pvd time series that ParaView opens into DIR, for "
                        "--taps (default: --tap)")
    p.add_argument("--vtk-only", action="store_true",
                   help="with --vtk: write the VTK files only, render nothing (no OpenGL "
                        "needed)")
    p.add_argument("--clip", default="y", choices=("x", "y", "z", "none"),
                   help="axis of the clip plane that opens the pack (default: y, the thin "
                        "direction of the cell); none to show everything")
    p.add_argument("--clip-at", type=float, default=0.5, metavar="FRACTION",
                   help="position of the clip plane as a fraction of the cell along its axis "
                        "(default 0.5)")
    p.add_argument("--keep", choices=("above", "below"), default="above",
                   help="side of the clip plane kept (default: above, away from the camera)")
    p.add_argument("--min-force", type=float, default=1.0, metavar="FACTOR",
                   help="forces scene: draw contacts with |f_n| >= FACTOR x the run's mean "
                        "|f_n| (default 1: the strong network); 0 draws all")
    p.add_argument("--since", type=int, default=None, metavar="TAP",
                   help="displacement reference state (default: the previous kept state)")
    p.add_argument("--lab-frame", action="store_true",
                   help="keep the affine part of the displacement (default: removed, since "
                        "only relative motion rearranges contacts)")
    p.add_argument("--scale", choices=("run", "stage", "shown"), default="run",
                   help="colour scale over all kept states of the run (default), over those "
                        "of the shown state's stage (gentle taps move beads by nm, compaction "
                        "taps by um: 'stage' resolves the former), or over the rendered taps "
                        "only; run and stage scales are cached")
    p.add_argument("--beads", choices=("auto", "glyph", "imposter"), default="auto",
                   help="sphere drawing: glyph meshes, shaded point imposters, or auto "
                        f"(glyphs up to {sc.GLYPH_LIMIT} beads)")
    p.add_argument("--size", type=_size, default=(800, 800), metavar="WxH",
                   help="image size in pixels (default 800x800)")
    p.set_defaults(func=run_command)


def run_command(args: argparse.Namespace) -> int:
    """Carry out ``taplab render``; returns the exit code."""
    opts = RenderOptions(scene=args.scene, field=args.field,
                         clip_axis=None if args.clip == "none" else args.clip,
                         clip_at=args.clip_at, clip_keep=args.keep, bead_style=args.beads,
                         min_force=args.min_force, since=args.since, lab_frame=args.lab_frame,
                         scale_over=args.scale, size=tuple(args.size))
    opts.validate()
    if args.fps <= 0:
        raise InputError("--fps", args.fps, "> 0")
    if args.vtk_only and args.vtk is None:
        raise InputError("--vtk-only", True, "together with --vtk DIR")
    if args.movie is not None and args.movie.suffix.lower() not in (".gif", ".mp4"):
        raise InputError("--movie", str(args.movie), "a file name ending in .gif or .mp4")
    with RunView(args.run) as run:
        kept = run.taps()
        if not kept:
            raise DataError(f"{run.layout.h5}: no kept state under /states")
        tap = run.check_tap(args.tap if args.tap is not None else kept[-1])
        try:
            if args.vtk_only:
                pass
            elif args.movie is not None:
                shown = _tap_range(args.taps or "all", kept)
                n = render_movie(run, shown, opts, args.movie, args.fps)
                print(f"wrote {args.movie} ({n} frames, taps up to {shown[-1]})")
            else:
                out = args.out or default_png(run, tap, opts)
                stats = render_tap(run, tap, opts, out)
                drawn = ", ".join(f"{k} {int(v)}" for k, v in stats.items())
                print(f"wrote {out} ({drawn})")
            if args.vtk is not None:
                taps = _tap_range(args.taps, kept) if args.taps else [tap]
                files = export_vtk(run, taps, args.vtk)
                print(f"wrote {len(files)} VTK files into {args.vtk}")
        except sc.RenderUnavailable as exc:
            raise ConfigError(f"cannot render off-screen here: {exc}") from None
    return 0
