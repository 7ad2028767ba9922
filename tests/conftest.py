"""Shared fixtures: the real LIGGGHTS binary, chromium, and one tiny run reused by many tests."""

from __future__ import annotations

import os

# Small eigen-decompositions and fits run 10-100x slower with OpenBLAS threads fighting
# for two shared cores; one thread per process (set before numpy loads).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
import shutil
from pathlib import Path

import browser
import pytest

DATA = Path(__file__).parent / "data"


def _liggghts() -> str | None:
    return shutil.which(os.environ.get("TAPLAB_LIGGGHTS", "liggghts"))


#: Markers whose tests need a program, the program's finder and what to say when it is missing.
NEEDS = {"liggghts": (_liggghts, "LIGGGHTS not installed (make setup installs it)"),
         "browser": (browser.chromium, "chromium not installed (make setup installs it)")}


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    if os.environ.get("CI"):
        return  # in CI a missing LIGGGHTS or chromium must fail loudly, not skip
    for marker, (find, reason) in NEEDS.items():
        if find():
            continue
        skip = pytest.mark.skip(reason=reason)
        for item in items:
            if marker in item.keywords:
                item.add_marker(skip)


@pytest.fixture(scope="session", autouse=True)
def _private_stage_cache(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Tests never read or fill the user's stage cache."""
    if "TAPLAB_CACHE" not in os.environ:
        os.environ["TAPLAB_CACHE"] = str(tmp_path_factory.mktemp("stage-cache"))


@pytest.fixture(scope="session")
def liggghts_bin() -> str:
    exe = _liggghts()
    if exe is None:
        pytest.fail("LIGGGHTS binary not found")
    return exe


@pytest.fixture(scope="session")
def chromium_bin() -> str:
    exe = browser.chromium()
    if exe is None:
        pytest.fail("chromium not found (make setup installs it from Debian)")
    return exe


@pytest.fixture(scope="session")
def tiny_run(tmp_path_factory: pytest.TempPathFactory, liggghts_bin: str) -> Path:
    """The shipped ``tiny`` protocol, run once for the session (about 20 s on one core)."""
    from taplab.workflow import protocol
    from taplab.workflow.runner import Runner, RunOptions

    out = tmp_path_factory.mktemp("tiny") / "run"
    Runner(protocol.read("tiny"), out, RunOptions(progress=False)).run()
    return out
