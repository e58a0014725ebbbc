from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("WANDB_MODE", "disabled")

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
