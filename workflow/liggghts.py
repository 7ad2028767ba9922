"""How to run LIGGGHTS: finding the binary, its version, and one deck as a subprocess.

What to run (a deck) is separate from how to run it (a :class:`Launcher`: the binary, the MPI
rank count and prefix). Each deck runs in its own process: LIGGGHTS calls ``exit(1)`` on any
error, which must not take the workflow down with it.
"""

from __future__ import annotations

import functools
import os
import re
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from taplab.workflow.errors import ConfigError, InputError, SimulationError

SUPPORTED_MAJOR = "3.8"
_VERSION_RE = re.compile(r"LIGGGHTS \(Version LIGGGHTS-PUBLIC ([0-9.]+)")
MARK = "TAPLAB "
#: A healthy segment writes a few MB of log; more means LIGGGHTS is looping on an error.
MAX_LOG_BYTES = int(os.environ.get("TAPLAB_MAX_LOG_BYTES", 512 * 2**20))


class _LogWatchdog(threading.Thread):
    """Kill the process if its log file outgrows MAX_LOG_BYTES (checked twice a second)."""

    def __init__(self, proc: subprocess.Popen, log: Path, flag: list[int]):
        super().__init__(daemon=True)
        self.proc, self.log, self.flag = proc, log, flag
        self._stop = threading.Event()

    def run(self) -> None:
        while not self._stop.wait(0.5):
            try:
                size = self.log.stat().st_size
            except OSError:
                continue
            if size > MAX_LOG_BYTES:
                self.flag.append(size)
                self.proc.kill()
                return

    def stop(self) -> None:
        self._stop.set()


@functools.lru_cache(maxsize=8)
def version(binary: str) -> str:
    """Version string of a LIGGGHTS binary, e.g. ``"3.8.0"``."""

    try:
        # in a scratch directory: LIGGGHTS opens its default log file even for -h
        with tempfile.TemporaryDirectory() as tmp:
            out = subprocess.run([binary, "-h"], capture_output=True, text=True, timeout=60,
                                 stdin=subprocess.DEVNULL, cwd=tmp)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise ConfigError(f"cannot run LIGGGHTS binary {binary!r}: {exc}") from None
    m = _VERSION_RE.search(out.stdout + out.stderr)
    if not m:
        raise ConfigError(f"{binary!r} does not look like LIGGGHTS (no version banner in its "
                          "output of -h)")
    return m.group(1)


def version_in_log(log: Path) -> str | None:
    """The version a LIGGGHTS log file's banner names, or ``None`` (no file, no banner)."""
    try:
        with open(log, errors="replace") as fh:
            head = fh.read(4096)
    except OSError:
        return None
    m = _VERSION_RE.search(head)
    return m.group(1) if m else None


def find_binary(name: str | None = None) -> str:
    """The LIGGGHTS executable: ``name``, else ``$TAPLAB_LIGGGHTS``, else ``liggghts`` on PATH."""
    name = name or os.environ.get("TAPLAB_LIGGGHTS") or "liggghts"
    path = shutil.which(name)
    if path is None:
        raise ConfigError(f"LIGGGHTS not found (looked for {name!r} on PATH). Install it with "
                          "'apt-get install liggghts' (or run 'make setup'), or set "
                          "TAPLAB_LIGGGHTS to the binary")
    return path


@dataclass(frozen=True)
class Launcher:
    """How a deck is launched: binary, ranks, and the MPI prefix for more than one rank."""

    binary: str
    np: int = 1
    mpirun: tuple[str, ...] = ("mpirun",)
    check_version: bool = True
    extra_env: dict[str, str] = field(default_factory=dict)

    @classmethod
    def default(cls, np: int = 1, binary: str | None = None) -> Launcher:
        """Find LIGGGHTS and check that it is a supported version."""
        exe = find_binary(binary)
        ver = version(exe)
        if not ver.startswith(SUPPORTED_MAJOR):
            raise ConfigError(f"LIGGGHTS {ver} at {exe} is not supported: taplab's decks are "
                              f"written for LIGGGHTS-PUBLIC {SUPPORTED_MAJOR}.x")
        if np < 1:
            raise InputError("--np", np, ">= 1")
        if np > 1 and shutil.which("mpirun") is None:
            raise ConfigError("--np > 1 needs mpirun (apt-get install openmpi-bin)")
        return cls(binary=exe, np=np)

    @property
    def version(self) -> str:
        return version(self.binary)

    def command(self, deck: str, log: str) -> list[str]:
        cmd = [self.binary, "-in", deck, "-log", log, "-echo", "log"]
        if self.np > 1:
            cmd = [*self.mpirun, "-np", str(self.np), *cmd]
        if shutil.which("stdbuf"):
            # line-buffered stdout, so progress lines arrive as they are printed
            cmd = ["stdbuf", "-oL", *cmd]
        return cmd

    def env(self) -> dict[str, str]:
        env = dict(os.environ)
        if os.geteuid() == 0:
            env.setdefault("OMPI_ALLOW_RUN_AS_ROOT", "1")
            env.setdefault("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        env.setdefault("OMP_NUM_THREADS", "1")
        env.update(self.extra_env)
        return env


@dataclass
class DeckResult:
    """What one LIGGGHTS process printed: its ``TAPLAB`` lines and the log path."""

    marks: list[str]
    log: Path
    returncode: int


def _excerpt(log: Path, output: list[str], n: int = 12) -> str:
    lines: list[str] = []
    if log.exists():
        lines = log.read_text(errors="replace").splitlines()
    if not lines:
        lines = output
    errors = [ln for ln in lines if "ERROR" in ln and not ln.lstrip().startswith(("if ", "print"))]
    tail = lines[-n:]
    return "\n".join(dict.fromkeys(errors[:5] + tail))


def run_deck(launcher: Launcher, deck: Path, on_mark: Callable[[str], None] | None = None,
             stage: str | None = None, tap: int | None = None) -> DeckResult:
    """Run ``deck`` in its own directory; raise :class:`SimulationError` if it failed.

    Parameters
    ----------
    launcher
        How to launch LIGGGHTS.
    deck
        The input deck; LIGGGHTS runs with the deck's directory as working directory.
    on_mark
        Called with each ``TAPLAB ...`` line as it is printed (progress).
    stage, tap
        Named in the error message if the run fails.
    """
    workdir = deck.parent
    log = workdir / "log.liggghts"
    cmd = launcher.command(deck.name, log.name)
    marks: list[str] = []
    output: list[str] = []
    flooded: list[int] = []
    with subprocess.Popen(cmd, cwd=workdir, env=launcher.env(), stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, text=True,
                          errors="replace", bufsize=1) as proc:
        assert proc.stdout is not None
        watchdog = _LogWatchdog(proc, log, flooded)
        watchdog.start()
        for line in proc.stdout:
            line = line.rstrip("\n")
            output.append(line)
            if len(output) > 400:
                del output[:200]
            if line.startswith(MARK):
                marks.append(line)
                if line.startswith(MARK + "tap ") and on_mark is not None:
                    on_mark(line)
        rc = proc.wait()
        watchdog.stop()
    if flooded:
        with open(log, "rb") as fh:
            head = fh.read(4000).decode(errors="replace")
        log.write_text(head + f"\n[log cut at {flooded[0]} bytes: LIGGGHTS was stopped]\n")
        raise SimulationError(f"LIGGGHTS wrote more than {MAX_LOG_BYTES} bytes of log and was "
                              "stopped (a corrupt restart file makes it repeat a warning "
                              "forever)", stage=stage, tap=tap,
                              log_excerpt="\n".join(head.splitlines()[-8:]), log_path=str(log))
    last_tap = tap
    for mk in marks:
        if mk.startswith(MARK + "tap "):
            last_tap = int(mk.split()[2]) + 1
    failed = None
    if rc != 0:
        failed = f"exit code {rc}"
    elif any(m.startswith(MARK + "BLOWUP") for m in marks):
        failed = next(m for m in marks if m.startswith(MARK + "BLOWUP"))[len(MARK):]
        failed += " (numerical blow-up: lower numerics.dt_fraction)"
    elif any(m.startswith(MARK + "ERROR") for m in marks):
        failed = next(m for m in marks if m.startswith(MARK + "ERROR"))[len(MARK):]
    elif not any(m == MARK + "DONE" for m in marks):
        failed = "the deck ended without reaching its end"
    text = "\n".join(output[-50:])
    if failed and "Lost atoms" in text:
        failed += ": beads left the box (a numerical blow-up: lower numerics.dt_fraction)"
    elif failed and "left the domain" in text:
        failed += ": the cell mesh left the simulation box"
    if failed:
        raise SimulationError(failed, stage=stage, tap=last_tap,
                              log_excerpt=_excerpt(log, output), log_path=str(log))
    return DeckResult(marks=marks, log=log, returncode=rc)


def parse_tap_mark(line: str) -> dict[str, float]:
    """``TAPLAB tap N step S ke K ...`` -> {"tap": N, "step": S, "ke": K, ...}."""
    parts = line.split()[1:]
    out: dict[str, float] = {}
    for key, val in zip(parts[::2], parts[1::2], strict=False):
        out[key] = int(val) if key in ("tap", "step", "nlid") else float(val)
    return out


def parse_resettle_mark(marks: list[str]) -> dict[str, float] | None:
    """``TAPLAB resettled checks N ke K`` (the re-settle after a modulus ramp) -> its numbers.

    Returns
    -------
    dict or None
        ``{"checks": N, "kinetic_energy_J": K}``; ``None`` when the deck did not re-settle.
    """
    for line in marks:
        parts = line.split()
        if parts[1:2] == ["resettled"] and len(parts) >= 6:
            return {"checks": int(parts[3]), "kinetic_energy_J": float(parts[5])}
    return None
