"""A single-node SLURM started for a test, and stopped after it (root, Debian's packages).

A private munged (its own key and socket) and a slurm.conf for this host in a scratch
folder, then slurmctld and slurmd; :func:`cluster` waits until ``sinfo`` shows the node idle
and yields the environment (``SLURM_CONF``) the client commands need. Nothing outside the
folder is touched; the daemons it started are stopped by their pid files, whatever happens.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

DAEMONS = ("munged", "slurmctld", "slurmd")
CLIENTS = ("sbatch", "sinfo", "squeue")


def missing() -> str | None:
    """Why a cluster cannot be started here (``None`` if it can)."""
    if os.geteuid() != 0:
        return "the test SLURM runs its daemons as root"
    for exe in (*DAEMONS, *CLIENTS):
        if shutil.which(exe) is None and not Path(f"/usr/sbin/{exe}").exists():
            return f"{exe} not installed (make setup installs Debian's slurm and munge)"
    return None


def _exe(name: str) -> str:
    return shutil.which(name) or f"/usr/sbin/{name}"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _conf(root: Path, host: str) -> str:
    mem = int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20 * 0.8)
    p1, p2 = _free_port(), _free_port()
    return "\n".join([
        "ClusterName=taplabtest", f"SlurmctldHost={host}", "SlurmUser=root",
        "SlurmdUser=root", "AuthType=auth/munge", f"AuthInfo=socket={root}/munge/munge.sock",
        "CredType=cred/munge", "ProctrackType=proctrack/linuxproc", "TaskPlugin=task/none",
        "SelectType=select/cons_tres", "SelectTypeParameters=CR_Core",
        f"StateSaveLocation={root}/state", f"SlurmdSpoolDir={root}/spool",
        f"SlurmctldPidFile={root}/slurmctld.pid", f"SlurmdPidFile={root}/slurmd.pid",
        f"SlurmctldLogFile={root}/slurmctld.log", f"SlurmdLogFile={root}/slurmd.log",
        f"SlurmctldPort={p1}", f"SlurmdPort={p2}", "ReturnToService=2", "MpiDefault=none",
        "JobCompType=jobcomp/none", "AccountingStorageType=accounting_storage/none",
        f"NodeName={host} CPUs={os.cpu_count()} RealMemory={mem} State=UNKNOWN",
        f"PartitionName=test Nodes={host} Default=YES MaxTime=INFINITE State=UP", ""])


def _stop(pid_file: Path) -> None:
    try:
        pid = int(pid_file.read_text().strip())
    except (OSError, ValueError):
        return
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGTERM)
    for _ in range(50):
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return
        time.sleep(0.1)
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGKILL)


@contextlib.contextmanager
def cluster(root: Path, timeout: float = 60.0) -> Iterator[dict[str, str]]:
    """Start a one-node SLURM in ``root``; yield the environment of its client commands."""
    root.mkdir(parents=True, exist_ok=True)
    root.chmod(0o755)  # munged wants its socket's directories searchable by all
    for sub in ("munge", "state", "spool"):
        (root / sub).mkdir(exist_ok=True)
    key = root / "munge" / "munge.key"
    key.write_bytes(os.urandom(1024))
    key.chmod(0o400)
    conf = root / "slurm.conf"
    conf.write_text(_conf(root, socket.gethostname()))
    env = {**os.environ, "SLURM_CONF": str(conf)}
    pids = [root / "munge" / "munged.pid", root / "slurmctld.pid", root / "slurmd.pid"]
    try:
        subprocess.run([_exe("munged"), "--force", f"--key-file={key}",
                        f"--socket={root}/munge/munge.sock", f"--pid-file={pids[0]}",
                        f"--log-file={root}/munge/munged.log",
                        f"--seed-file={root}/munge/seed"], check=True, env=env)
        subprocess.run([_exe("slurmctld"), "-f", str(conf)], check=True, env=env)
        subprocess.run([_exe("slurmd"), "-f", str(conf)], check=True, env=env)
        t0 = time.monotonic()
        while True:
            out = subprocess.run(["sinfo", "-h", "-o", "%t"], env=env, capture_output=True,
                                 text=True).stdout.split()
            if out and out[0] in ("idle", "mix"):
                break
            if time.monotonic() - t0 > timeout:
                log = (root / "slurmctld.log").read_text()[-2000:] if (
                    root / "slurmctld.log").exists() else ""
                raise RuntimeError(f"the test SLURM's node is not idle after {timeout} s "
                                   f"(sinfo: {out}); slurmctld.log ends:\n{log}")
            time.sleep(0.5)
        yield env
    finally:
        for pid in reversed(pids):
            _stop(pid)


def wait_for(env: dict[str, str], job: str, timeout: float) -> None:
    """Wait until job ``job`` (an array too) has left the queue."""
    t0 = time.monotonic()
    while subprocess.run(["squeue", "-h", "-j", job], env=env, capture_output=True,
                         text=True).stdout.strip():
        if time.monotonic() - t0 > timeout:
            raise TimeoutError(f"job {job} still queued or running after {timeout} s")
        time.sleep(1.0)
