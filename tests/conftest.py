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
