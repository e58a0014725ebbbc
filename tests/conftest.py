from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("WANDB_MODE", "disabled")

import torch

from rawmpc_lit.env import make_env

CRUISE = np.zeros(3, dtype=np.float32)


@pytest.fixture
def highway():
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 8})
    yield env
    env.close()


@pytest.fixture(autouse=True)
def private_stage_cache(tmp_path, monkeypatch):
    """Every test trains into its own stage cache (``cache_dir`` reads RAWMPC_CACHE)."""
    monkeypatch.setenv("RAWMPC_CACHE", str(tmp_path / "stage-cache"))


def pytest_configure(config: pytest.Config) -> None:
    """In a worker of ``pytest -n`` (several tests side by side), torch and the processes a test
    starts take one thread each, so the tests do not fight over the cores."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        os.environ["OMP_NUM_THREADS"] = "1"
        torch.set_num_threads(1)
