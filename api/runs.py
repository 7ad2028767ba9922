"""One run directory from Python: :class:`Run` and its kept rest states, :class:`State`.

Everything is read through :class:`taplab.workflow.rundata.RunData`, the one reader of a run
directory; ``run.h5`` is opened for each read and closed after it, so that a ``Run`` held in a
notebook never keeps the file open while ``taplab analyze`` or ``taplab fit`` rewrites it.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from taplab.analysis.pipeline.analyze import AnalyzeOptions, analyze_run
from taplab.analysis.pipeline.fit import FitOptions, fit_run
from taplab.tables import options, taps_frame
from taplab.workflow import layout
from taplab.workflow.errors import InputError, TaplabError
from taplab.workflow.rundata import RunData

if TYPE_CHECKING:
    import pandas as pd

#: The groups of a kept rest state (``/states/TTTTTT/...`` of run.h5).
STATE_GROUPS = ("particles", "pairs", "walls")


@dataclass(frozen=True)
class State:
    """A kept rest state: the beads, their contacts and the box, as numpy arrays (SI units).

    Attributes
    ----------
    tap
        The tap after which the pile was at rest (0: the prepared pack, before any tap).
    stage
        The kind of the stage that produced it (``"compact"``, ``"gentle"``, ...).
    attrs
        The state's attributes in run.h5 (``timestep``, ``time_s`` [s], ...).
    particles
        Every particle dataset by name: ``id``, ``type``, ``position`` (n, 3) [m], ``radius``
        (n,) [m], ``velocity`` (n, 3) [m/s] and ``loaded`` (1: the bead carries the
        overburden) where kept.
    pairs
        The bead-bead contacts (``id_i``, ``id_j``, ``pos_i``, ``pos_j`` [m], ``force``,
        ``force_normal``, ``force_tangential`` [N], ``history`` [m], ``overlap`` [m]), or
        ``{}`` when the state kept no contacts.
    walls
        The bead-wall contacts (``id_particle``, ``id_mesh``, ``id_triangle``,
        ``pos_contact``, ``pos_particle`` [m], forces [N]), or ``{}``.
    box
        (3, 2) bounds [m] of the simulation box along x, y, z, or ``None``.
    """

    tap: int
    stage: str
    attrs: dict[str, Any]
    particles: dict[str, np.ndarray] = field(repr=False)
    pairs: dict[str, np.ndarray] = field(repr=False)
    walls: dict[str, np.ndarray] = field(repr=False)
    box: np.ndarray | None = field(repr=False)

    def _particle(self, name: str) -> np.ndarray | None:
        return self.particles.get(name)

    @property
    def id(self) -> np.ndarray | None:
        """(n,) particle ids (``None`` when the state kept no particles)."""
        return self._particle("id")

    @property
    def position(self) -> np.ndarray | None:
        """(n, 3) particle centres [m]."""
        return self._particle("position")

    @property
    def radius(self) -> np.ndarray | None:
        """(n,) particle radii [m]."""
        return self._particle("radius")

    @property
    def velocity(self) -> np.ndarray | None:
        """(n, 3) particle velocities [m/s], ``None`` where not kept."""
        return self._particle("velocity")

    @property
    def loaded(self) -> np.ndarray | None:
        """(n,) 1 for a bead carrying the overburden, ``None`` where not recorded."""
        return self._particle("loaded")

    @property
    def n_particles(self) -> int:
        """How many particles the state holds (0 when it kept only contacts)."""
        return 0 if self.id is None else len(self.id)

    @property
    def n_contacts(self) -> int:
        """How many bead-bead contacts the state holds."""
        ids = self.pairs.get("id_i")
        return 0 if ids is None else len(ids)


def as_path(value: Any, name: str, what: str) -> Path:
    """``value`` as a :class:`~pathlib.Path`, or an :class:`InputError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, str | os.PathLike):
        raise InputError(name, value, f"a path (str or os.PathLike) of {what}")
    return Path(value)


def _tap_number(tap: Any) -> int:
    if isinstance(tap, bool) or not isinstance(tap, int | np.integer):
        raise InputError("tap", tap, "an integer: the tap after which a state was kept "
                         "(Run.kept_taps)")
    return int(tap)


def _listing(values: list[int], most: int = 8) -> str:
    if len(values) <= most:
        return ", ".join(map(str, values))
    head = ", ".join(map(str, values[: most - 2]))
    return f"{head}, ..., {values[-1]} ({len(values)} in all)"


class Run:
    """A run directory (``taplab run`` made it; ``taplab analyze`` and ``fit`` add to it).

    Parameters
    ----------
    path
        The run directory (it holds ``params.json`` and ``run.h5``).

    Raises
    ------
    InputError
        When ``path`` is not a run directory.

    Notes
    -----
    The parameters, the summary and the fit are read on first use and kept; :meth:`refresh`
    (called by :meth:`analyze` and :meth:`compute_fit`) reads them again.
    """

    def __init__(self, path: str | os.PathLike[str]):
        what = f"a run directory (holding {layout.PARAMS} or {layout.H5})"
        self.path = as_path(path, "path", what)
        self._data = RunData(self.path)
        if not (self.path.is_dir() and (self._data.has_params or self._data.layout.h5.is_file())):
            raise InputError("path", str(self.path), what)

    def __repr__(self) -> str:
        try:
            status = repr(self.status)
        except TaplabError as exc:  # a damaged summary.json: say so, do not fail to print
            status = f"unreadable ({exc})"
        return f"Run({str(self.path)!r}, status={status})"

    @property
    def label(self) -> str:
        """The directory's name (``replica=2``, ``taps=20``: its label in a set)."""
        return self.path.name

    def refresh(self) -> Run:
        """Forget what was read, so that the next access reads the files again."""
        self._data.close()
        self._data = RunData(self.path)
        return self

    # ------------------------------------------------------------------ files
    @property
    def params(self) -> dict[str, Any]:
        """``params.json``: every input and derived number of the run."""
        return self._data.params

    @property
    def summary(self) -> dict[str, Any]:
        """``summary.json``: status, costs, the prepared pack, stages and per-tap rows."""
        return self._data.summary

    @property
    def status(self) -> str | None:
        """``"complete"`` for a finished run, else what the summary says (``None``: none)."""
        return self.summary.get("status")

    @property
    def notes(self) -> list[str]:
        """What reading the run had to say (a derived file rebuilt from the segments)."""
        return list(self._data.notes)

    @property
    def taps(self) -> pd.DataFrame:
        """The per-tap table of ``summary.json``, one row per tap, indexed by tap number.

        The columns and their units are listed in ``docs/python.md`` (and in
        ``frame.attrs["units"]``); ``sliding_fraction_by_slip_m`` is split into one column per
        slip threshold, ``sliding_fraction_by_slip_m[1e-09]`` for 1 nm.
        """
        return taps_frame(self.summary.get("taps") or [])

    @property
    def fit(self) -> dict[str, Any] | None:
        """``fit.json`` as a dict, ``None`` when the run has not been fitted."""
        return self._data.fit_json() or None

    # ------------------------------------------------------------------ states
    @property
    def kept_taps(self) -> list[int]:
        """The taps after which a rest state was kept, ascending (0: the prepared pack)."""
        with self._data:
            return self._data.kept_taps()

    @property
    def probing_stage(self) -> str | None:
        """The probing (gentle) stage, as every command picks it (``None`` if none)."""
        with self._data:
            return self._data.probing_stage()

    def state(self, tap: int) -> State:
        """The rest state kept after tap ``tap``, read whole.

        Raises
        ------
        InputError
            When no state was kept after that tap (the message lists those that were).
        DataError
            When the state cannot be read (a segment file it links to is gone).
        """
        tap = _tap_number(tap)
        with self._data:
            kept = self._data.kept_taps()
            if tap not in kept:
                raise InputError("tap", tap, "a tap with a kept state: "
                                 + (_listing(kept) if kept else "none (the run kept none)"),
                                 str(self.path))
            view = self._data.state(tap)
            groups = {g: view.columns(g) or {} for g in STATE_GROUPS}
            return State(tap=view.tap, stage=view.stage, attrs=view.attrs, box=view.box(),
                         **groups)

    def states(self) -> list[State]:
        """Every kept rest state, in tap order (each read whole: mind a long run)."""
        return [self.state(t) for t in self.kept_taps]

    # ------------------------------------------------------------------ work
    def analyze(self, **options_: Any) -> dict[str, Any]:
        """Run ``taplab analyze`` on this run (in place), then reread it.

        Parameters
        ----------
        **options_
            Fields of :class:`taplab.analysis.pipeline.analyze.AnalyzeOptions`:
            ``slip_tolerance``, ``coulomb_tolerance``, ``depth_bins``, ``figures``,
            ``ignore_lock``.

        Returns
        -------
        dict
            What :func:`~taplab.analysis.pipeline.analyze.analyze_run` returns (``taps``,
            ``per_amplitude``, ``controls``, ``notes``).
        """
        opts = options(AnalyzeOptions, options_, "Run.analyze (AnalyzeOptions)")
        try:
            return analyze_run(self.path, opts)
        finally:
            self.refresh()

    def compute_fit(self, **options_: Any) -> dict[str, Any]:
        """Run ``taplab fit`` on this run (writes ``fit.json``), then reread it.

        Parameters
        ----------
        **options_
            Fields of :class:`taplab.analysis.pipeline.fit.FitOptions` (``figures``,
            ``stage``, ``method``, ``probe_height``, ...).

        Returns
        -------
        dict
            The new :attr:`fit`.
        """
        opts = options(FitOptions, options_, "Run.compute_fit (FitOptions)")
        try:
            return fit_run(self.path, opts)
        finally:
            self.refresh()
