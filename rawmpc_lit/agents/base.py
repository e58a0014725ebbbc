"""What every agent of the benchmark is: reset on a route, then one action per policy step.

An agent sees the observation's ``bev`` and ``ego`` (``seg`` is ground truth, for training
targets only) and the step's ``info``. Privileged agents (the IDM/MOBIL driver, the simulator
oracle) also use the live scenario they are given at ``reset``; ``env_config`` names the scenario
config entries an agent needs (e.g. ``expert_in_info``), which the benchmark applies.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import gymnasium as gym
import numpy as np


class Agent(Protocol):
    env_config: Mapping[str, Any]

    def reset(self, env: gym.Env) -> None:
        """A new route starts in ``env`` (already reset)."""

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        """The ``(steer, throttle, brake)`` action for the current step."""
