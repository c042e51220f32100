"""Shared fixtures: tiny scenes and a small geometry, so tests check against brute force quickly."""

from __future__ import annotations

import os

os.environ.setdefault("RL_LOGGING_LEVEL", "WARNING")
if "PYTEST_XDIST_WORKER" in os.environ:
    # one OpenMP thread per test worker (set before torch loads; the processes tests start inherit it):
    # the workers are the parallelism, and torch's threads beside a second worker oversubscribe the
    # cores (make test on 2 workers: 176 -> 131 s here)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from dtlab.envs.scene import Scene  # noqa: E402

SHARED = Path(__file__).resolve().parents[2] / "shared"


def random_scene(rng: np.random.Generator, T: int, W: int, scenario: str = "cloud", p_nodata: float = 0.05, p=(0.6, 0.25, 0.15)) -> Scene:
    """A scene of i.i.d. classes (many ties) with some no-data pixels."""
    classes = rng.choice(3, size=(T, W), p=p).astype(np.uint8)
    classes[rng.random((T, W)) < p_nodata] = 255
    return Scene(classes, scenario, name=f"rand{T}x{W}")


@pytest.fixture(autouse=True)
def _sb3_log_folder(tmp_path_factory, monkeypatch):
    """SB3's default logger makes a folder ``SB3-<time>`` in the system's temp dir per ``learn``
    ($SB3_LOGDIR overrides it): keep them in pytest's temp folders (the client scripts the tests
    start inherit the variable)."""
    monkeypatch.setenv("SB3_LOGDIR", str(tmp_path_factory.getbasetemp() / "sb3-logs"))


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
