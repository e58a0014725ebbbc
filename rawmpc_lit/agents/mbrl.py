"""The model-based RL baseline (paper Table 9, "Reinforcement Learning" control pattern).

Table 9 keeps RaWMPC's world model and swaps the controller: instead of ranking candidate
sequences by their predicted cost (predictive control), a policy learned inside the world model
drives. Here that policy is a Dreamer-style actor-critic trained in imagination
(``rawmpc_lit.lit.imagination_module``); this module holds its networks and the agent.

Faithful: the same world model, trained by the same stage on the same sample budget; the
reward of an imagined step is the planner's own per-step cost term (Eq. 5-6) negated.
Adapted (the paper does not specify its RL baseline): the actor and critic read the world
model's state tokens (each token projected to a few features, then flattened) plus the ego
speed and the goal offset in the current ego frame; the policy is a tanh-squashed Gaussian
mapped onto the action box; the agent executes its mean action, one per policy step.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch
from omegaconf import DictConfig
from torch import nn
from torch.distributions import (
    AffineTransform,
    ComposeTransform,
    Distribution,
    Independent,
    Normal,
    TanhTransform,
    TransformedDistribution,
)

from rawmpc_lit.env.action import ACTION_HIGH, ACTION_LOW
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.models.encoders import EGO_SCALES
from rawmpc_lit.models.world_model import WorldModel

ACTION_CENTRE = torch.from_numpy((ACTION_HIGH + ACTION_LOW) / 2)
ACTION_HALF_RANGE = torch.from_numpy((ACTION_HIGH - ACTION_LOW) / 2)
EGO_INPUTS = 4
"""Speed, goal direction (2) and log goal distance."""


def squash(u: torch.Tensor) -> torch.Tensor:
    """Unbounded ``(..., 3)`` -> the action box: steer in [-1, 1], throttle and brake in [0, 1]."""
    return torch.tanh(u) * ACTION_HALF_RANGE.to(u) + ACTION_CENTRE.to(u)


class StateFeatures(nn.Module):
    """State tokens ``(..., S, d)``, ego speed ``(...)`` [m/s] and the goal offset ``(..., 2)``
    [m] in the current ego frame -> ``(..., S * token_features + 4)``."""

    def __init__(self, state_tokens: int, d_model: int, token_features: int) -> None:
        super().__init__()
        self.project = nn.Sequential(nn.LayerNorm(d_model), nn.Linear(d_model, token_features))
        self.size = state_tokens * token_features + EGO_INPUTS

    def forward(self, state: torch.Tensor, speed: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        distance = torch.linalg.vector_norm(goal, dim=-1, keepdim=True)
        ego = torch.cat(
            [
                speed[..., None] / EGO_SCALES[0],
                goal / (distance + 1.0),
                torch.log1p(distance) / np.log1p(EGO_SCALES[1]),
            ],
            dim=-1,
        )
        return torch.cat([self.project(state).flatten(-2), ego], dim=-1)


def mlp(inputs: int, hidden: int, outputs: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(inputs, hidden),
        nn.ELU(),
        nn.Linear(hidden, hidden),
        nn.ELU(),
        nn.Linear(hidden, outputs),
    )


class Actor(nn.Module):
    """``pi(a | s)``: a diagonal Gaussian squashed by tanh onto the action box."""

    def __init__(
        self,
        state_tokens: int,
        d_model: int,
        hidden: int = 128,
        token_features: int = 8,
        min_std: float = 0.1,
        max_std: float = 1.5,
    ) -> None:
        super().__init__()
        self.features = StateFeatures(state_tokens, d_model, token_features)
        self.head = mlp(self.features.size, hidden, 6)
        self.min_std, self.max_std = min_std, max_std

    def _gaussian(
        self, state: torch.Tensor, speed: torch.Tensor, goal: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        mean, raw_std = self.head(self.features(state, speed, goal)).chunk(2, dim=-1)
        mean = 5.0 * torch.tanh(mean / 5.0)  # keeps tanh off saturation, so gradients flow
        std = self.min_std + (self.max_std - self.min_std) * torch.sigmoid(raw_std)
        return mean, std

    def forward(self, state: torch.Tensor, speed: torch.Tensor, goal: torch.Tensor) -> Distribution:
        """The action distribution (reparameterised: ``rsample`` carries gradients)."""
        mean, std = self._gaussian(state, speed, goal)
        box = AffineTransform(ACTION_CENTRE.to(mean), ACTION_HALF_RANGE.to(mean), event_dim=1)
        # One composed transform, cached: the log-probability of a sample reuses its pre-tanh
        # value instead of inverting tanh (which is unstable near the box's edges).
        squashing = ComposeTransform([TanhTransform(), box], cache_size=1)
        return TransformedDistribution(Independent(Normal(mean, std), 1), squashing)

    def mean_action(
        self, state: torch.Tensor, speed: torch.Tensor, goal: torch.Tensor
    ) -> torch.Tensor:
        """The deterministic action: the squashed mean ``(..., 3)``."""
        return squash(self._gaussian(state, speed, goal)[0])


class Critic(nn.Module):
    """``v(s)``: the expected discounted return from a state. The network's output is multiplied
    by ``scale`` (the trainer uses the effective horizon ``1 / (1 - gamma)``), so that it is of the
    order of one step's reward and a few optimisation steps reach the scale of the returns."""

    def __init__(
        self,
        state_tokens: int,
        d_model: int,
        hidden: int = 128,
        token_features: int = 8,
        scale: float = 1.0,
    ) -> None:
        super().__init__()
        self.features = StateFeatures(state_tokens, d_model, token_features)
        self.head = mlp(self.features.size, hidden, 1)
        self.scale = scale

    def forward(self, state: torch.Tensor, speed: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        return self.scale * self.head(self.features(state, speed, goal))[..., 0]


class MBRLAgent:
    """Drives with the actor's mean action on the world model's encoding of the current
    observation (one env). The actor's input is the current state tokens, which the world
    model's encoder computes from the current frame alone: no history is kept."""

    env_config: Mapping[str, Any] = {}

    def __init__(self, world_model: WorldModel, actor: Actor) -> None:
        self.world_model = world_model.eval()
        self.actor = actor.eval()

    def reset(self, env: Any = None) -> None:
        """Nothing carries over between routes."""

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        bev = torch.from_numpy(np.asarray(obs["bev"], np.float32))[None, None]
        ego = torch.from_numpy(np.asarray(obs["ego"], np.float32))[None, None]
        with torch.inference_mode():
            _, state = self.world_model.encode_history(bev, ego, ego.new_zeros(1, 0, 3))
            action = self.actor.mean_action(state, ego[:, -1, 0], ego[:, -1, 5:7])
        return action[0].numpy().astype(np.float32)


def load_actor(path: Path, world_model: WorldModel) -> Actor:
    """The actor of an ``ImaginationModule`` checkpoint (``mbrl.ckpt``)."""
    checkpoint = torch.load(path, map_location="cpu", weights_only=True)
    hp = checkpoint["hyper_parameters"]
    actor = Actor(
        world_model.cfg.state_tokens, world_model.cfg.d_model, hp["hidden"], hp["token_features"]
    )
    weights = checkpoint["state_dict"]
    actor.load_state_dict(
        {name.removeprefix("actor."): v for name, v in weights.items() if name.startswith("actor.")}
    )
    return actor


def build_mbrl(cfg: DictConfig, run_dir: Path) -> MBRLAgent:
    """``agent=mbrl`` from a finished run: its world model and the actor trained in it."""
    run_dir = Path(run_dir)
    world_model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model
    return MBRLAgent(world_model, load_actor(run_dir / "mbrl.ckpt", world_model))
