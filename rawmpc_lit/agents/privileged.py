"""Agents that read the simulator: the rule-based driver and the oracle planner.

- ``IDMAgent`` (``agent=idm``): highway-env's IDM/MOBIL driver on the scenario's route (the
  rule-based baseline; the same driver logs the warm-up clips).
- ``OracleAgent`` (``agent=oracle``): predictive control (Eq. 1, 6) whose "world model" is a deep
  copy of the live simulator for every candidate (the privileged upper bound); its candidates
  are random smooth sequences from ``CandidateSampler``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from omegaconf import DictConfig

from rawmpc_lit.planning.candidates import CandidateSampler
from rawmpc_lit.planning.controller import Plan, PredictiveController
from rawmpc_lit.planning.predictors import OraclePredictor
from rawmpc_lit.planning.settings import planner_settings


class IDMAgent:
    env_config: Mapping[str, Any] = {"expert_in_info": True}

    def reset(self, env: gym.Env) -> None:
        """Nothing to reset: the driver lives in the scenario."""

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        return np.asarray(info["expert_action"], dtype=np.float32)


class OracleAgent:
    env_config: Mapping[str, Any] = {}
    controller: PredictiveController

    def __init__(
        self,
        weights: Mapping[str, float],
        horizon: int,
        num_candidates: int,
        replan_every: int = 1,
        seed: int = 0,
        terminal_events: Sequence[str] = (),
    ) -> None:
        if not 1 <= replan_every <= horizon:
            raise ValueError(f"replan_every must be in [1, horizon={horizon}], got {replan_every}")
        self.controller = PredictiveController(
            OraclePredictor(), weights, True, horizon, num_candidates, terminal_events
        )
        self.replan_every = replan_every
        self.sampler, self.rng = CandidateSampler(), np.random.default_rng(seed)
        self.env: gym.Env | None = None
        self.last_plan: Plan | None = None
        self._queue: list[np.ndarray] = []

    def reset(self, env: gym.Env) -> None:
        self.env, self._queue = env, []

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        if self.env is None:
            raise RuntimeError("OracleAgent.reset(env) must be called before act")
        if not self._queue:
            n, horizon = self.controller.num_candidates, self.controller.horizon
            candidates = torch.from_numpy(self.sampler.sample(n, horizon, self.rng))[None]
            self.last_plan = self.controller.plan(self.env, candidates)
            self._queue = list(self.last_plan.actions[0, : self.replan_every].numpy())
        return np.asarray(self._queue.pop(0), dtype=np.float32)


def build_idm(cfg: DictConfig, run_dir: Path | None) -> IDMAgent:
    return IDMAgent()


def build_oracle(cfg: DictConfig, run_dir: Path | None) -> OracleAgent:
    p = planner_settings(cfg.planner)  # an evaluation's config.yaml may predate an option
    return OracleAgent(
        p["event_weights"],
        p["horizon"],
        p["num_candidates"],
        cfg.agent.replan_every,
        cfg.seed,
        tuple(p["terminal_events"]),
    )
