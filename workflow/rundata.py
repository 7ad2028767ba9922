"""The one reader of a run directory: :class:`RunData`.

Everything that reads a run (``taplab analyze``, ``fit``, ``render``, ``report``) goes through
it: the run's parameters and what they say about the scene (material, window, periodicity,
walls), the per-tap table ``/taps``, the rule that picks the probing stage, and the kept rest
states ``/states/TTTTTT`` of ``run.h5`` (layout in :mod:`taplab.workflow.layout`), read lazily,
one dataset at a time. ``run.h5`` is opened here and only here.

``run.h5`` and ``summary.json`` are derived from the segments (:mod:`taplab.workflow.derived`):
when one is missing or cannot be read and the segments are there, it is rebuilt from them on
first use (under the run's lock), and :attr:`RunData.notes` says so. Rebuilding rather than
stopping with "cannot open" is safe because both files are pure functions of the segments; what
a rebuild cannot restore is what ``taplab analyze`` and ``taplab fit`` added (``/analysis``,
``/fit``, the yield fractions in ``summary.json``), and the note says to rerun them.
"""

from __future__ import annotations

import contextlib
import json
import shutil
from collections.abc import Iterator
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from taplab.workflow import derived, layout, store
from taplab.workflow.errors import DataError, InputError, TaplabError
from taplab.workflow.h5groups import Group, StateView, plain, text
from taplab.workflow.layout import H5, SUMMARY, RunLayout
from taplab.workflow.packing import Window
from taplab.workflow.protocol import Protocol
from taplab.workflow.rundir import RunDir

#: What ``taplab analyze`` and ``taplab fit`` add to each derived file, lost when it is rebuilt.
ADDED_LATER = {H5: "its /analysis and /fit groups (rerun taplab analyze and taplab fit)",
               SUMMARY: "its yield fractions and contact statistics (rerun taplab analyze)"}


class MaterialParams(NamedTuple):
    """The bead material recorded in ``params.json`` (``scene.beads``)."""

    youngs_modulus_pa: float
    poisson_ratio: float
    friction: float


class RunData:
    """Read access to one run directory.

    Parameters
    ----------
    root
        The run directory (layout in :mod:`taplab.workflow.layout`).
    rebuild
        Rebuild a missing or damaged ``run.h5`` or ``summary.json`` from the segments.

    Notes
    -----
    ``run.h5`` is opened on first use and held open until :meth:`close` (or the end of a
    ``with`` block); the :class:`StateView` objects read from it are valid until then.
    """

    def __init__(self, root: str | Path, rebuild: bool = True):
        self.root = Path(root)
        self.layout = RunLayout(self.root)
        self.rebuild_allowed = rebuild
        self.notes: list[str] = []
        self._h5: Any = None
        self._params: dict[str, Any] | None = None
        self._summary: dict[str, Any] | None = None
        self._taps: dict[str, np.ndarray] | None = None

    # ------------------------------------------------------------------ files
    def __enter__(self) -> RunData:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close ``run.h5`` (it is reopened on the next read)."""
        if self._h5 is not None:
            self._h5.close()
            self._h5 = None
            self._taps = None

    @property
    def has_params(self) -> bool:
        """Whether the directory holds ``params.json``."""
        return self.layout.params.is_file()

    @property
    def has_h5(self) -> bool:
        """Whether ``run.h5`` exists or can be rebuilt from segments."""
        return self.layout.h5.is_file() or self._rebuildable()

    def _rebuildable(self) -> bool:
        return (self.rebuild_allowed and self.has_params
                and any(self.root.glob(f"stages/*/seg*/{derived.RECORD}")))

    def _rebuild(self, which: set[str], why: str) -> None:
        proto = self.protocol()
        with RunDir(self.root, proto).locked():
            # another process may have rebuilt them since we looked: check again, locked
            which = which & derived.damaged(self.layout)
            if which:
                derived.rebuild(self.layout, proto, which)
        for name in sorted(which):
            self.notes.append(f"{self.root / name} {why}: rebuilt from the segments under "
                              f"{self.root / 'stages'}; {ADDED_LATER[name]} are lost with it")

    def open(self) -> RunData:
        """Open ``run.h5`` now (rebuilding it if it is missing or damaged); returns self.

        Raises
        ------
        InputError
            Without ``run.h5`` and without segments to build it from.
        DataError
            When ``run.h5`` cannot be read and cannot be rebuilt.
        """
        self._file()
        return self

    def _file(self) -> Any:
        if self._h5 is not None:
            return self._h5
        import h5py

        path = self.layout.h5
        if not path.is_file():
            if not self._rebuildable():
                raise InputError("RUN", str(self.root), "a run directory holding run.h5 "
                                 "(run it first)")
            self._rebuild({H5}, "was missing")
        try:
            self._h5 = h5py.File(path, "r")
        except OSError as exc:
            if not self._rebuildable():
                raise DataError(f"{path}: cannot open as HDF5 ({exc}); it is derived from the "
                                "segments of a run, and this directory has none to rebuild it "
                                "from") from None
            self._rebuild({H5}, f"could not be read ({exc})")
            self._h5 = h5py.File(path, "r")
        return self._h5

    def attrs(self) -> dict[str, Any]:
        """Root attributes of ``run.h5`` (versions, run hash), without ``params_json``."""
        return {k: plain(v) for k, v in self._file().attrs.items() if k != "params_json"}

    def group(self, path: str) -> Group | None:
        """A group of ``run.h5`` such as ``analysis/yields``, or ``None``."""
        h5 = self._file()
        if path not in h5 or not hasattr(h5[path], "keys"):
            return None
        return Group(h5[path], f"/{path}", self.layout.h5)

    # ------------------------------------------------------------------ parameters
    def params_json(self) -> dict[str, Any]:
        """``params.json`` itself (a :class:`DataError` if damaged, ``{}`` if absent)."""
        if not self.has_params:
            return {}
        try:
            data = store.read_json(self.layout.params)
        except ValueError as exc:
            raise DataError(f"{self.layout.params} is damaged ({exc}): it identifies the run; "
                            "restore it") from None
        return data if isinstance(data, dict) else {}

    @property
    def params(self) -> dict[str, Any]:
        """The run parameters: ``params.json``, else the copy in ``run.h5``, else ``{}``."""
        if self._params is None:
            if self.has_params:
                self._params = self.params_json()
            elif self.layout.h5.is_file():
                text = self._file().attrs.get("params_json")
                try:
                    self._params = json.loads(text(text)) if text is not None else {}
                except json.JSONDecodeError:
                    self._params = {}
            else:
                self._params = {}
        return self._params

    def protocol(self) -> Protocol:
        """The run's protocol, from ``params.json`` (its name and canonical inputs).

        Raises
        ------
        DataError
            When ``params.json`` is damaged or does not record the inputs (a hand-made run).
        """
        return derived.protocol_of(self.params_json(), str(self.layout.params))

    def _scene(self, part: str) -> dict[str, Any]:
        scene = self.params.get("scene")
        value = scene.get(part) if isinstance(scene, dict) else None
        return value if isinstance(value, dict) else {}

    def cell(self) -> dict[str, Any]:
        """``scene.cell`` of the parameters (inputs and derived sizes), ``{}`` if unknown."""
        return self._scene("cell")

    def beads(self) -> dict[str, Any]:
        """``scene.beads`` of the parameters, ``{}`` if unknown."""
        return self._scene("beads")

    def material_params(self) -> MaterialParams:
        """Young's modulus (Pa), Poisson ratio and friction of the beads, as simulated.

        Raises
        ------
        InputError
            When ``scene.beads`` lacks one of them or holds a non-number.
        """
        beads = self.beads()
        try:
            return MaterialParams(float(beads["youngs_modulus_pa"]),
                                  float(beads["poisson_ratio"]), float(beads["friction"]))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError("scene.beads", str(exc), "youngs_modulus_pa, poisson_ratio and "
                             "friction as numbers", str(self.layout.params)) from None

    def modulus_at(self, tap: int) -> float:
        """Young's modulus [Pa] the beads had at the rest state after tap ``tap``.

        A stage may have its own modulus (``youngs_modulus_used_pa`` of its entry in
        ``params.json``); tap 0 is the prepared pack's, stage 0. Falls back on the scene's.
        """
        base = self.material_params().youngs_modulus_pa
        stages = self.params.get("stages")
        taps = self.taps
        stage_index = 0
        if tap > 0 and "index" in taps and "stage_index" in taps:
            hit = np.nonzero(np.asarray(taps["index"], dtype=np.int64) == tap)[0]
            if hit.size:
                stage_index = int(np.asarray(taps["stage_index"])[hit[0]])
        if isinstance(stages, list) and 0 <= stage_index < len(stages):
            entry = stages[stage_index]
            used = entry.get("youngs_modulus_used_pa") if isinstance(entry, dict) else None
            if isinstance(used, (int, float)) and not isinstance(used, bool):
                return float(used)
        return base

    def youngs_moduli(self) -> tuple[float | None, float | None]:
        """The simulated (softened) and the real Young's modulus [Pa], ``None`` if unknown."""
        beads = self.beads()
        out = []
        for key in ("youngs_modulus_pa", "youngs_modulus_real_pa"):
            v = beads.get(key)
            out.append(float(v) if isinstance(v, (int, float)) and not isinstance(v, bool)
                       else None)
        return out[0], out[1]

    def periodic(self) -> tuple[bool, bool]:
        """Whether the window is periodic along x and along y.

        From ``scene.cell.periodic_x`` / ``periodic_y``; else from the walls recorded in
        ``scene.cell.walls`` (an axis without walls is periodic); else the scene's defaults,
        periodic in x and walled in y.
        """
        cell = self.cell()
        walls = cell.get("walls")
        out = []
        for axis, default in (("x", True), ("y", False)):
            flag = cell.get(f"periodic_{axis}")
            if isinstance(flag, bool):
                out.append(flag)
            elif isinstance(walls, list):
                out.append(not any(str(w).startswith(axis) for w in walls))
            else:
                out.append(default)
        return out[0], out[1]

    def walls(self) -> tuple[str, ...]:
        """Names of the cell's walls: ``scene.cell.walls``, else from :meth:`periodic`."""
        walls = self.cell().get("walls")
        if isinstance(walls, list):
            return tuple(str(w) for w in walls)
        px, py = self.periodic()
        return ("bottom", *(() if px else ("x_lo", "x_hi")), *(() if py else ("y_lo", "y_hi")))

    def _length(self, key: str) -> float | None:
        """``scene.cell.<key>_m``, else ``<key>_diameters`` times the bead diameter."""
        cell = self.cell()
        size = cell.get(f"{key}_m")
        d = self.beads().get("diameter_m")
        if not size and d and cell.get(f"{key}_diameters"):
            size = float(cell[f"{key}_diameters"]) * float(d)
        return float(size) if size else None

    def window_size(self) -> tuple[float | None, float | None]:
        """Lateral size [m] of the simulated window along x and y, ``None`` if unknown."""
        return self._length("window_x"), self._length("window_y")

    def fill_height(self) -> float | None:
        """Height [m] the pile was filled to, ``None`` if unknown."""
        return self._length("fill_height")

    def window(self) -> Window | None:
        """The window of the packing fractions, ``None`` when its size is not recorded."""
        lx, ly = self.window_size()
        if lx is None or ly is None:
            return None
        px, py = self.periodic()
        return Window(lx, ly, px, py)

    def periods(self) -> np.ndarray | None:
        """(3,) period of each axis [m], ``inf`` where walled; ``None`` if a size is unknown."""
        out = np.full(3, np.inf)
        for axis, (periodic, size) in enumerate(zip(self.periodic(), self.window_size(),
                                                    strict=True)):
            if not periodic:
                continue
            if size is None:
                return None
            out[axis] = size
        return out

    # ------------------------------------------------------------------ summary
    @property
    def summary(self) -> dict[str, Any]:
        """``summary.json``, rebuilt from the segments if missing or damaged (else ``{}``)."""
        if self._summary is None:
            path = self.layout.summary
            data: Any = {}
            if not path.is_file() and self._rebuildable():
                self._rebuild({SUMMARY}, "was missing")
            if path.is_file():
                try:
                    data = store.read_json(path)
                except ValueError as exc:
                    if not self._rebuildable():
                        raise DataError(f"{path} is damaged ({exc}) and this directory has no "
                                        "segments to rebuild it from") from None
                    self._rebuild({SUMMARY}, f"could not be read ({exc})")
                    data = store.read_json(path)
            self._summary = data if isinstance(data, dict) else {}
            taps = self._summary.get("taps")
            stages = self._summary.get("stages") or []
            old_taps = taps and any("quiet" not in t for t in taps)
            # written before stage entries said how their re-settle ended: none has the key
            old_stages = bool(stages) and not any("resettle" in e for e in stages)
            if (old_taps or old_stages) and self.has_params:
                # a summary written before taps said whether the pile came to rest, or before
                # stages said how their re-settle ended; a hand-made run, or an old
                # params.json today's inputs refuse: left as read
                with contextlib.suppress(TaplabError, OSError, KeyError, TypeError,
                                         ValueError):
                    proto = self.protocol()
                    if old_stages:
                        derived.fill_resettles(self._summary, self.layout, proto)
                    derived.mark_quiet_summary(self._summary, proto.scene.quiet_energy())
        return self._summary

    def fit_json(self) -> dict[str, Any]:
        """``fit.json`` as ``taplab fit`` wrote it, ``{}`` when the run was not fitted.

        Also the fit of a sweep directory (one row per member), or of a set of replicas.

        Raises
        ------
        DataError
            When the file exists but is not a JSON object (rerun ``taplab fit``).
        """
        path = self.layout.fit
        if not path.is_file():
            return {}
        try:
            data = store.read_json(path)
        except ValueError as exc:
            raise DataError(f"{path} is damaged ({exc}); rerun taplab fit") from None
        if not isinstance(data, dict):
            raise DataError(f"{path} holds no JSON object; rerun taplab fit")
        return data

    def write_summary(self, summary: dict[str, Any]) -> None:
        """Replace ``summary.json`` (atomically)."""
        store.write_json_atomic(self.layout.summary, summary)
        self._summary = summary

    # ------------------------------------------------------------------ taps
    @property
    def taps(self) -> dict[str, np.ndarray]:
        """The per-tap table ``/taps`` as columns (a group of datasets or one compound one)."""
        if self._taps is None:
            h5 = self._file()
            out: dict[str, np.ndarray] = {}
            node = h5.get("taps")
            if node is not None and hasattr(node, "keys"):
                for k in node:
                    a = node[k][()]
                    out[k] = np.array([text(v) for v in a]) if a.dtype.kind in "OS" else a
            elif node is not None:
                arr = node[()]
                for k in arr.dtype.names or ():
                    a = arr[k]
                    out[k] = np.array([text(v) for v in a]) if a.dtype.kind in "OS" else a
            self._taps = out
        return self._taps

    def probing_stage(self) -> str | None:
        """The probing (gentle) stage: the one of weakest tap amplitude > 0 with kept states.

        The one rule every command uses. Stages are named as in the ``stage`` column of
        ``/taps`` (their kind). A rest state kept after tap ``t`` (group ``/states/TTTTTT``)
        belongs to the stage of tap ``t``, so the state kept just before a stage's first tap
        belongs to the stage before. A stage's amplitude is the smallest finite amplitude
        > 0 among its taps: taps of amplitude 0 (null taps) never make a stage the probing
        one. Ties go to the stage with more kept states, then to the one kept first. Without
        an amplitude column every stage with kept states ties; without a tap table the
        states' own ``stage`` attributes are counted. ``None`` when no stage qualifies.
        """
        taps = self.taps
        if "stage" in taps and "index" in taps and len(taps["stage"]):
            idx = np.asarray(taps["index"], dtype=np.int64)
            names = np.asarray(taps["stage"]).astype(str)
            stage_of = dict(zip(idx.tolist(), names.tolist(), strict=True))
            kept: dict[str, int] = {}
            for tap in self.kept_taps():
                name = stage_of.get(tap)
                if name is not None:
                    kept[name] = kept.get(name, 0) + 1
            amp = {n: 0.0 for n in kept}
            if "amplitude_m" in taps:
                a = np.asarray(taps["amplitude_m"], dtype=float)
                for name in kept:
                    vals = a[(names == name) & np.isfinite(a) & (a > 0)]
                    amp[name] = float(vals.min()) if vals.size else np.nan
            candidates = [n for n in kept if np.isfinite(amp[n])]
            if not candidates:
                return None
            return min(candidates, key=lambda n: (amp[n], -kept[n]))
        counts: dict[str, int] = {}
        for s in self.iter_states():
            counts[s.stage] = counts.get(s.stage, 0) + 1
        return max(counts, key=lambda n: counts[n]) if counts else None

    def stage_amplitude(self, stage: str | None) -> float | None:
        """Smallest finite amplitude > 0 [m] of the taps of ``stage``, ``None`` if none."""
        taps = self.taps
        if stage is None or "stage" not in taps or "amplitude_m" not in taps:
            return None
        a = np.asarray(taps["amplitude_m"], dtype=float)
        a = a[(np.asarray(taps["stage"]).astype(str) == stage) & np.isfinite(a) & (a > 0)]
        return float(a.min()) if a.size else None

    # ------------------------------------------------------------------ states
    def kept_taps(self) -> list[int]:
        """Tap numbers of the kept rest states (the names of ``/states/*``), ascending."""
        states = self._file().get("states")
        return [] if states is None else sorted(int(k) for k in states if k.isdigit())

    def state(self, tap: int) -> StateView:
        """The rest state kept after tap ``tap``.

        Raises
        ------
        DataError
            When there is no such state, or it links to a segment file that is gone (states
            are external links into ``stages/``; a moved or partial copy breaks them).
        """
        h5 = self._file()
        key = layout.tap_name(tap)
        states = h5.get("states")
        where = f"{self.layout.h5}: snapshot /{layout.state_key(tap)}"
        if states is None or states.get(key, getlink=True) is None:
            raise DataError(f"{where}: no such kept state")
        try:
            node = states[key]
        except (KeyError, OSError) as exc:
            target = getattr(states.get(key, getlink=True), "filename", "?")
            raise DataError(f"{where}: cannot open ({exc}); it links to {target}, "
                            "relative to the run directory") from None
        return StateView(node, int(tap), self.layout.h5)

    def iter_states(self) -> Iterator[StateView]:
        """Every kept rest state, in tap order."""
        for tap in self.kept_taps():
            yield self.state(tap)

    # ------------------------------------------------------------------ writing
    @contextlib.contextmanager
    def rewrite(self) -> Iterator[Any]:
        """A writable copy of ``run.h5`` (an ``h5py.File``), renamed over it on success.

        The copy is cheap: the states are links into the segments. A failure or a kill leaves
        the old file as it was. Readers reopen the new file on their next read.
        """
        import h5py

        self._file()  # rebuilt first if needed
        self.close()
        with store.atomic_path(self.layout.h5) as tmp:
            shutil.copyfile(self.layout.h5, tmp)
            with h5py.File(tmp, "r+") as h5:
                yield h5
