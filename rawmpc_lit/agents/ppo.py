"""The model-free RL baseline (``agent=ppo``, the "RL" row of the paper's Table 1).

stable-baselines3 PPO on RaWMPC's inputs and actions: the observation keeps only ``bev`` and
``ego`` (``PolicyObservation``; ``seg`` is ground truth), the action is the (steer, throttle,
brake) box, and the reward is the scenario's own (metres of route progress minus the events of
the step weighted by ``planner.event_weights``, Eq. 6's per-step cost negated). The policy is a
``MultiInputPolicy`` whose features extractor is the BC baseline's ``DrivingEncoder`` (strided
convs over the BEV, an MLP over the world model's normalised ego features): SB3's default
``CombinedExtractor`` would not treat a float (C, 64, 64) box as an image and would flatten it
into its MLP. ``normalize_images`` is off (the BEV is already scaled: [0, 1], its velocity
channels [-1, 1]).

The sample budget is RaWMPC's: at most ``cfg.train.budget`` environment frames, spent in whole
rollouts of ``n_steps`` steps on each of the ``cfg.train.envs`` envs (``n_steps`` is the
config's, shrunk so that the budget splits into equal rollouts; see ``rollout_sizes``). With
``cfg.train.workers`` above 1 (null: one per core) the envs step in ``SubprocVecEnv`` processes
(one per env, SB3's), started by SB3's forkserver:
a script that calls ``train_ppo`` needs the ``if __name__ == "__main__":`` guard
(``python -m rawmpc_lit.train`` has it).

Writes ``run_dir/ppo.zip`` atomically (a temporary file, then ``os.replace``) and the training
curves through ``cfg.logger`` (version ``ppo``).
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium import spaces
from lightning.pytorch.loggers import Logger as LightningLogger
from omegaconf import DictConfig, OmegaConf
from stable_baselines3 import PPO
from stable_baselines3.common.logger import KVWriter, Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv

from rawmpc_lit.agents.bc import DrivingEncoder
from rawmpc_lit.env.collector import default_workers, scenario_per_env
from rawmpc_lit.env.registry import make_env
from rawmpc_lit.env_configs import extra_scenarios
from rawmpc_lit.stages import make_logger, stage

POLICY_KEYS = ("bev", "ego")
"""The observation entries an agent may read."""


class PolicyObservation(gym.ObservationWrapper):
    """Keeps only ``bev`` and ``ego`` of the scenario's observation."""

    def __init__(self, env: gym.Env) -> None:
        super().__init__(env)
        self.observation_space = spaces.Dict(
            {key: env.observation_space[key] for key in POLICY_KEYS}
        )

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {key: observation[key] for key in POLICY_KEYS}


def policy_env(env_id: str, config: Mapping[str, Any]) -> gym.Env:
    """A scenario with the policy's observation (module level: ``SubprocVecEnv`` pickles it)."""
    return PolicyObservation(make_env(env_id, config))


def monitored_policy_env(env_id: str, config: Mapping[str, Any], seed: int) -> gym.Env:
    """``policy_env`` as SB3's ``make_vec_env`` prepares each of its envs: the action space
    seeded, a ``Monitor`` around it (its episode statistics reach the logs)."""
    env = policy_env(env_id, config)
    env.action_space.seed(seed)
    return Monitor(env)


class DrivingFeatures(BaseFeaturesExtractor):
    """SB3 features extractor around ``DrivingEncoder``."""

    def __init__(self, observation_space: spaces.Dict, features: int = 128) -> None:
        super().__init__(observation_space, features_dim=features)
        self.encoder = DrivingEncoder(observation_space["bev"].shape[0], features)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        return self.encoder(observations["bev"], observations["ego"])


def rollout_sizes(budget: int, n_steps: int, n_envs: int) -> tuple[int, int]:
    """``(n_steps, total_timesteps)``: at most ``n_steps`` per env and rollout, as many equal
    rollouts as fit ``budget`` frames without exceeding it (``total <= budget``)."""
    if budget < n_envs:
        raise ValueError(f"a budget of {budget} frames cannot step {n_envs} envs once")
    rollouts = math.ceil(budget / (n_steps * n_envs))
    steps = budget // (rollouts * n_envs)
    return steps, steps * n_envs * rollouts


class LightningWriter(KVWriter):
    """Forwards SB3's scalar records to a Lightning logger (CSV or W&B, as ``cfg.logger``)."""

    def __init__(self, logger: LightningLogger) -> None:
        self.logger = logger

    def write(
        self, key_values: dict[str, Any], key_excluded: dict[str, tuple[str, ...]], step: int = 0
    ) -> None:
        scalars = {
            key: float(value)
            for key, value in key_values.items()
            if isinstance(value, numbers.Real | np.number)
        }
        self.logger.log_metrics(scalars, step)

    def close(self) -> None:
        self.logger.finalize("success")


def sb3_device(accelerator: str) -> str:
    """SB3's device for a Lightning ``trainer.accelerator``."""
    return "cuda" if accelerator == "gpu" else "cpu"


def training_envs(cfg: DictConfig) -> VecEnv:
    """``train.envs`` envs of ``cfg.env``'s scenario and ``train.extra_scenarios``: env ``i``
    drives scenario ``i mod 1+len``, as RaWMPC's collection does. Each in its own process unless
    ``train.workers`` is 1 (the processes never change the data: env ``i`` is seeded
    ``seed + i``). Their rewards weigh the events by ``planner.event_weights``, the lambda_j of
    RaWMPC's cost (Eq. 6), so that both optimise the same trade of progress against risk."""
    env = OmegaConf.to_container(cfg.env, resolve=True)
    n_envs = cfg.train.envs
    weights = {"event_weights": OmegaConf.to_container(cfg.planner.event_weights, resolve=True)}
    scenarios = [(env["id"], env["config"]), *extra_scenarios(cfg)]
    picked = scenario_per_env([(name, {**config, **weights}) for name, config in scenarios], n_envs)
    parallel = n_envs > 1 and (cfg.train.workers or default_workers()) > 1
    vec_env_cls = SubprocVecEnv if parallel else DummyVecEnv
    vec_env = vec_env_cls(
        [
            partial(monitored_policy_env, name, config, cfg.seed + i)
            for i, (name, config) in enumerate(picked)
        ]
    )
    vec_env.seed(cfg.seed)
    return vec_env


@stage(
    "env",
    "train.budget",
    "train.envs",
    "train.extra_scenarios",
    "planner.event_weights",
    "agent",
    "trainer.accelerator",
    "seed",
)
def train_ppo(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """PPO on ``training_envs`` for (at most) ``cfg.train.budget`` frames."""
    a = cfg.agent
    n_envs = cfg.train.envs
    n_steps, total = rollout_sizes(cfg.train.budget, a.n_steps, n_envs)
    vec_env = training_envs(cfg)
    model = PPO(
        "MultiInputPolicy",
        vec_env,
        learning_rate=a.lr,
        n_steps=n_steps,
        batch_size=min(a.batch_size, n_steps * n_envs),
        n_epochs=a.n_epochs,
        gamma=a.gamma,
        gae_lambda=a.gae_lambda,
        ent_coef=a.ent_coef,
        clip_range=a.clip_range,
        policy_kwargs={
            "features_extractor_class": DrivingFeatures,
            "features_extractor_kwargs": {"features": a.features},
            "normalize_images": False,
            "log_std_init": a.log_std_init,
        },
        device=sb3_device(cfg.trainer.accelerator),
        seed=cfg.seed,
    )
    model.set_logger(Logger(None, [LightningWriter(make_logger(cfg, run_dir, "ppo"))]))
    try:
        model.learn(total_timesteps=total)
    finally:
        vec_env.close()
    model.logger.dump(model.num_timesteps)  # the last update's train/ records
    model.logger.close()
    part = run_dir / "ppo.part.zip"
    model.save(part)
    os.replace(part, run_dir / "ppo.zip")
    returns = [episode["r"] for episode in model.ep_info_buffer]  # the last 100 episodes
    return {
        "timesteps": int(model.num_timesteps),
        "n_envs": n_envs,
        "n_steps": n_steps,
        "mean_episode_return": float(np.mean(returns)) if returns else None,
    }


class PPOAgent:
    """The trained PPO policy, acting deterministically (the Gaussian's mean, clipped)."""

    env_config: Mapping[str, Any] = {}

    def __init__(self, model: PPO) -> None:
        self.model = model

    def reset(self, env: Any = None) -> None:
        """Nothing to reset: the policy is reactive."""

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        action, _ = self.model.predict({key: obs[key] for key in POLICY_KEYS}, deterministic=True)
        return np.asarray(action, dtype=np.float32).reshape(3)


def build_ppo(cfg: DictConfig, run_dir: Path) -> PPOAgent:
    """``agent=ppo`` from a finished run directory's ``ppo.zip`` (on the CPU)."""
    return PPOAgent(PPO.load(Path(run_dir) / "ppo.zip", device="cpu"))
