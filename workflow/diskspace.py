"""How much disk a run will take, and refusing to start one the disk cannot hold.

The estimate counts what the runner writes: per kept state the parsed particles and contacts
(``states.h5``), per segment a restart file, a log, the deck and the cell mesh, and the text
dumps of one segment that exist until they are parsed (all of them with ``--keep-dumps``).
Byte costs are calibrated on two tiny runs (the shipped ``tiny`` protocol, 138 beads, and a
110-bead pack, LIGGGHTS 3.8): a particle row is 68 B (id, type, position, radius, velocity),
a pair 169 B, a wall contact 176 B, the restart 406 B per bead. Contact counts are upper
bounds for frictional packs (coordination number up to 5, i.e. 2.5 pairs per bead; measured
1.8 in the 110-bead pack) and a capped compaction is counted at its cap, so the estimate errs
on the large side: 1.2x the parsed states and 1.9-2.4x the whole directory of those runs,
where the bound on the relaxation checks of the preparation's log dominates.

Set ``TAPLAB_DISK_CHECK=off`` to skip the check (a file system whose free space is misreported).
"""

from __future__ import annotations

import math
import os
import shutil
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from taplab.workflow import derived
from taplab.workflow.errors import ConfigError
from taplab.workflow.layout import RunLayout
from taplab.workflow.protocol import Prepare, Protocol, TapStage

#: bytes per row of a kept state in states.h5 (uncompressed HDF5 datasets, see ingest.py)
PARTICLE_ROW = 68
PAIR_ROW = 169
WALL_ROW = 176
#: HDF5 object headers per dataset (measured ~750 B; a particle group has 5, pairs and walls 10)
DATASET_HEADER = 800
#: text dump bytes per row (LIGGGHTS dump custom / local, %g formatting)
PARTICLE_TEXT = 120
PAIR_TEXT = 360
WALL_TEXT = 260
#: restart file: per bead (position, velocity, omega, contact history) plus header
RESTART_PER_BEAD = 420
RESTART_FIXED = 4096
#: pairs per bead: half the coordination number, at most ~5 in a frictional pack
PAIRS_PER_BEAD = 2.5
#: wall contacts per wall area in bead diameters squared (measured 0.69 on the 110-bead cell)
WALL_CONTACTS_PER_D2 = 0.8
#: log bytes: echoed deck and setup per segment, then each ``run`` command of a tap cycle or
#: a relaxation check (measured 735 B per run); every check is counted, though a pile that
#: goes quiet stops early (the tiny preparation ran 224 of its 2032 allowed)
LOG_FIXED = 8_000
LOG_PER_RUN = 750
#: deck, cell mesh and record per segment; record bytes per tap
SEGMENT_FIXED = 40_000
RECORD_PER_TAP = 500
#: run.h5 and summary.json per tap (written twice at once: the old one and its replacement)
OUTPUT_PER_TAP = 1_000
OUTPUT_FIXED = 40_000
#: warn when the run would leave less than this fraction of the free space
WARN_FRACTION = 0.8


@dataclass(frozen=True)
class Estimate:
    """Bytes a run writes, by kind, and the counts they come from."""

    n_particles: int
    particle_states: int
    contact_states: int
    segments: int
    taps: int
    states_bytes: int
    restart_bytes: int
    log_bytes: int
    dump_bytes: int
    other_bytes: int

    @property
    def total_bytes(self) -> int:
        """Everything the run directory holds at the end (plus the transient dumps)."""
        return (self.states_bytes + self.restart_bytes + self.log_bytes + self.dump_bytes
                + self.other_bytes)


def _wall_area_d2(proto: Protocol) -> float:
    cell = proto.scene.cell
    lx, ly = cell.window_x_diameters, cell.window_y_diameters
    h = cell.fill_height_diameters
    area = lx * ly  # the floor
    if not cell.periodic_x:
        area += 2 * ly * h
    if not cell.periodic_y:
        area += 2 * lx * h
    return area


def _stage_counts(st: TapStage) -> tuple[int, int, int]:
    """(particle states, contact states, segments) of a tap stage, as the runner keeps them."""
    if st.taps == 0:
        return 0, 0, 0
    targeted = st.stops_early
    seg_len = st.segment_taps
    segments = math.ceil(st.taps / seg_len)
    ends = set(range(seg_len, st.taps, seg_len)) | {st.taps}
    kept_p = set(st.kept("particles")) | ends
    kept_c = set(st.kept("contacts")) | ({st.taps} | (ends if targeted else set()))
    return len(kept_p), len(kept_c), segments


def estimate(proto: Protocol, keep_dumps: bool = False) -> Estimate:
    """Estimate the bytes ``proto`` writes into its run directory.

    Parameters
    ----------
    proto
        The protocol to run.
    keep_dumps
        Whether the text dumps are kept after parsing (``taplab run --keep-dumps``).

    Returns
    -------
    Estimate
        Byte counts by kind; ``total_bytes`` is the sum.
    """
    scene = proto.scene
    n = scene.cell.count(scene.beads)
    pairs = PAIRS_PER_BEAD * n
    walls = WALL_CONTACTS_PER_D2 * _wall_area_d2(proto)
    relax = scene.relaxation
    checks = math.ceil(relax.max_s / relax.check_interval_s)
    text_p = PARTICLE_TEXT * n
    text_c = PAIR_TEXT * pairs + WALL_TEXT * walls
    n_p = n_c = segments = taps = runs = 0
    one_segment = text_p + text_c  # the preparation's dumps
    for st in proto.stages:
        if isinstance(st, Prepare):
            # the prepared pack is kept whole (particles and contacts); the settling loop
            # runs at most settle_max_s / check_interval_s checks
            n_p, n_c, segments = n_p + 1, n_c + 1, segments + 1
            runs += math.ceil(st.settle_max_s / relax.check_interval_s) + checks
            continue
        p, c, s = _stage_counts(st)
        n_p, n_c, segments, taps = n_p + p, n_c + c, segments + s, taps + st.taps
        cycles = st.cycles if st.cycles is not None else scene.vibration.cycles
        runs += st.taps * (cycles + checks)
        if s:
            # the last segment of a stage may hold more states than the average one
            one_segment = max(one_segment, (math.ceil(p / s) + 1) * text_p
                              + (math.ceil(c / s) + 1) * text_c)
    particle_state = PARTICLE_ROW * n + 5 * DATASET_HEADER
    contact_state = PAIR_ROW * pairs + WALL_ROW * walls + 20 * DATASET_HEADER
    # the dumps of one segment exist until they are parsed, all of them if kept
    dump = max(n_p * text_p + n_c * text_c, one_segment) if keep_dumps else one_segment
    return Estimate(
        n_particles=n, particle_states=n_p, contact_states=n_c, segments=segments, taps=taps,
        states_bytes=int(n_p * particle_state + n_c * contact_state),
        restart_bytes=int(segments * (RESTART_PER_BEAD * n + RESTART_FIXED)),
        log_bytes=int(segments * LOG_FIXED + runs * LOG_PER_RUN),
        dump_bytes=int(dump),
        other_bytes=int(segments * SEGMENT_FIXED + taps * (RECORD_PER_TAP + 2 * OUTPUT_PER_TAP)
                        + 2 * OUTPUT_FIXED),
    )


def directory_bytes(root: Path) -> int:
    """Bytes already in ``root`` (files only; hard links counted once)."""
    seen: set[tuple[int, int]] = set()
    total = 0
    for dirpath, _dirs, files in os.walk(root):
        for name in files:
            try:
                st = os.lstat(os.path.join(dirpath, name))
            except OSError:
                continue
            if (st.st_dev, st.st_ino) not in seen:
                seen.add((st.st_dev, st.st_ino))
                total += st.st_size
    return total


def human(n: float) -> str:
    """``1234567`` -> ``"1.2 MB"`` (decimal units, as ``df -H`` prints them)."""
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if abs(n) < 1000 or unit == "TB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1000
    return f"{n:.1f} TB"  # pragma: no cover


def _disabled() -> bool:
    return os.environ.get("TAPLAB_DISK_CHECK", "").strip().lower() in ("off", "0", "no")


def _need(est: Estimate, root: Path, keep_dumps: bool) -> tuple[int, int]:
    """Bytes still to write, (kept, transient): the dumps are transient unless kept.

    What ``root`` already holds is taken off the kept part.
    """
    have = directory_bytes(root) if root.exists() else 0
    transient = 0 if keep_dumps else est.dump_bytes
    return max(est.total_bytes - transient - have, 0), transient


def _free(root: Path) -> int:
    probe = Path(root)
    while not probe.exists() and probe != probe.parent:
        probe = probe.parent
    return shutil.disk_usage(probe).free


def check_set(runs: Sequence[tuple[Path, Protocol]], keep_dumps: bool = False,
              free_bytes: int | None = None, jobs: int | None = None) -> None:
    """:func:`check` for runs that will write side by side (a sweep, a replica set).

    Each run is checked against the space the runs before it leave, so a set the disk cannot
    hold is refused before its first run starts, not when its last one fills the disk. What a
    run keeps adds up over the set; its transient text dumps (deleted once parsed) exist for
    at most ``jobs`` runs at a time (default: every run at once), so the dumps of the
    ``jobs - 1`` largest others are held back for each run. Warnings are left to each run's
    own :func:`check`.
    """
    if _disabled() or not runs:
        return
    free = _free(runs[0][0]) if free_bytes is None else free_bytes
    todo = [(Path(root), proto) for root, proto in runs
            if not derived.finished(RunLayout(Path(root)), proto)]  # a finished run resumes
    estimates = [estimate(proto, keep_dumps) for _, proto in todo]
    needs = [_need(est, root, keep_dumps) for est, (root, _) in zip(estimates, todo,
                                                                      strict=True)]
    at_once = len(todo) if jobs is None else max(1, min(jobs, len(todo)))
    kept = 0
    for i, ((root, proto), (k, _)) in enumerate(zip(todo, needs, strict=True)):
        beside = sorted((t for j, (_, t) in enumerate(needs) if j != i), reverse=True)
        others = sum(beside[: at_once - 1])
        try:
            check(proto, root, keep_dumps, free_bytes=free - kept - others,
                  warn=lambda _text: None)
        except ConfigError as exc:
            also = f", and the dumps of {at_once - 1} running beside it" if at_once > 1 else ""
            raise ConfigError(f"{exc} (the space left after the members before it in the "
                              f"set{also})") from None
        kept += k


def check(proto: Protocol, root: Path, keep_dumps: bool = False, free_bytes: int | None = None,
          warn: Callable[[str], None] | None = None) -> Estimate:
    """Refuse (:class:`ConfigError`) a run the disk under ``root`` cannot hold; warn when tight.

    What ``root`` already holds (a resumed run) is subtracted from the estimate.

    Parameters
    ----------
    proto
        The protocol about to run.
    root
        The run directory (it may not exist yet).
    keep_dumps
        Whether the text dumps are kept.
    free_bytes
        Free space to assume, instead of asking the file system (tests).
    warn
        Called with a one-line warning; default prints it to stderr.

    Returns
    -------
    Estimate
        The estimate the decision was taken on.
    """
    est = estimate(proto, keep_dumps)
    if _disabled():
        return est
    root = Path(root)
    need = sum(_need(est, root, keep_dumps))
    if free_bytes is None:
        free_bytes = _free(root)
    what = (f"{proto.name!r} needs about {human(need)} more in {root} ({est.n_particles} beads, "
            f"{est.particle_states} particle and {est.contact_states} contact states, "
            f"{est.segments} restart files)")
    if need > free_bytes:
        raise ConfigError(f"not enough disk space: {what}, but only {human(free_bytes)} is "
                          "free. Free some space, keep fewer states (keep_particles, "
                          "keep_contacts), or set TAPLAB_DISK_CHECK=off if the estimate is "
                          "wrong for this file system")
    if need > WARN_FRACTION * free_bytes:
        text = f"disk space is tight: {what}, of {human(free_bytes)} free"
        if warn is None:
            print(f"taplab: warning: {text}", file=sys.stderr, flush=True)
        else:
            warn(text)
    return est
