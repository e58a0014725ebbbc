"""The MBRL baseline: lambda-returns, the action box, step-wise imagination, that the actor-critic
learns the right way in a known toy world, and ``agent=mbrl`` end to end at ``scale=smoke``."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from helpers import preset
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from torch import nn

from rawmpc_lit.agents.mbrl import Actor, build_mbrl
from rawmpc_lit.env import EVENT_TYPES, make_env
from rawmpc_lit.env.action import ACTION_HIGH, ACTION_LOW
from rawmpc_lit.lit.imagination_module import ImaginationModule, lambda_returns
from rawmpc_lit.models import WorldModel
from rawmpc_lit.models.world_model import Decoded
from rawmpc_lit.paths import CONFIG_DIR
from rawmpc_lit.train import run

WEIGHTS = OmegaConf.to_container(OmegaConf.load(CONFIG_DIR / "planner" / "default.yaml"))[
    "event_weights"
]


def train_cfg(run_dir: Path, *overrides: str):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(
            config_name="train",
            overrides=["agent=mbrl", f"run_dir={run_dir}", "train.workers=1", *overrides],
        )


@pytest.mark.parametrize(
    ("lam", "expected"),
    [
        (0.5, [6.5, 12.0]),  # R1 = 2 + .5 * 20; R0 = 1 + .5 * (.5 * 10 + .5 * 12)
        (0.0, [6.0, 12.0]),  # one-step TD targets: r_k + gamma v_{k+1}
        (1.0, [7.0, 12.0]),  # Monte Carlo, bootstrapped at the end: 1 + .5 * (2 + .5 * 20)
    ],
)
def test_lambda_returns_of_a_hand_computed_case(lam: float, expected: list[float]) -> None:
    rewards = torch.tensor([[1.0, 2.0]])
    values = torch.tensor([[0.0, 10.0, 20.0]])
    returns = lambda_returns(rewards, values, gamma=0.5, lam=lam)
    torch.testing.assert_close(returns, torch.tensor([expected]))


def test_every_action_lies_in_the_box() -> None:
    torch.manual_seed(0)
    actor = Actor(state_tokens=3, d_model=8)
    state = torch.randn(512, 3, 8) * torch.logspace(-2, 3, 512)[:, None, None]
    speed = torch.rand(512) * 40
    goal = torch.randn(512, 2) * 1000
    policy = actor(state, speed, goal)
    samples = policy.rsample((20,))
    low, high = torch.from_numpy(ACTION_LOW), torch.from_numpy(ACTION_HIGH)
    for actions in (samples, actor.mean_action(state, speed, goal)):
        assert torch.isfinite(actions).all()
        assert ((actions >= low) & (actions <= high)).all()
    assert torch.isfinite(policy.log_prob(samples)).all()
    assert samples[..., 0].min() < -0.5 and samples[..., 0].max() > 0.5  # it does explore


def test_imagining_step_by_step_reproduces_the_rollout() -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    h = model.cfg.history
    bev, ego = torch.rand(2, h, model.cfg.bev_channels, 64, 64), torch.randn(2, h, 7)
    cache, state = model.encode_history(bev, ego, torch.rand(2, h - 1, 3))
    actions = torch.rand(2, 4, 3)
    with torch.no_grad():
        expected = model.rollout(cache, state, actions[:, None])[:, 0]
        first = cache.length // model.cfg.block_tokens
        for k in range(4):
            state, cache = model.imagine_step(cache, state, actions[:, k], first + k)
            torch.testing.assert_close(state, expected[:, k], atol=1e-5, rtol=1e-5)


class ToyWorld(nn.Module):
    """A differentiable stand-in for the world model. A state is one token (speed, x, 0, 0,
    throttle): each step throttle adds 1 m/s and brake takes it away, and the ego moves straight
    ahead by its speed. In the ``risky`` world a vehicle collision becomes likely as soon as the
    throttle passes 0.3, whatever the progress."""

    def __init__(self, risky: bool) -> None:
        super().__init__()
        self.cfg = SimpleNamespace(
            state_tokens=1,
            d_model=5,
            max_horizon=16,
            block_tokens=4,
            ego_target_scales=(30.0, 50.0, 2.0, 0.1),
        )
        self.risky = risky

    def encode_history(self, bev, ego, actions):
        state = torch.zeros(len(ego), 1, 5)
        state[:, 0, 0] = ego[:, -1, 0]
        return None, state

    def imagine_step(self, cache, state, action, time):
        speed = state[:, 0, 0] + action[:, 1] - action[:, 2]
        zero = torch.zeros_like(speed)
        return torch.stack([speed, state[:, 0, 1] + speed, zero, zero, action[:, 1]], -1)[
            :, None
        ], None

    def decode(self, states, masks=False):
        s = states[:, 0]
        collision = 20 * (s[:, 4:] - 0.3) if self.risky else torch.full_like(s[:, 4:], -20.0)
        quiet = torch.full((len(s), len(EVENT_TYPES) - 1), -20.0)
        ego = s[:, :4] / s.new_tensor(self.cfg.ego_target_scales)
        return Decoded(
            event_logits=torch.cat([collision, quiet], -1), ego=ego, z_c=None, seg_logits=None
        )


@pytest.mark.parametrize("risky", [False, True])
def test_imagined_training_drives_the_policy_towards_the_better_throttle(risky: bool) -> None:
    """Full throttle makes the most progress; in the risky world it also crashes."""
    torch.manual_seed(0)
    module = ImaginationModule(
        ToyWorld(risky), WEIGHTS, horizon=3, hidden=32, lr_actor=3e-3, lr_critic=3e-3
    )
    optimizer = module.configure_optimizers()
    ego = torch.zeros(8, 1, 7)
    ego[..., 0] = torch.linspace(5.0, 25.0, 8)[:, None]  # [m/s]
    ego[..., 5] = 500.0  # the goal 500 m straight ahead
    batch = {"bev": torch.zeros(8, 1, 1, 1, 1), "ego": ego, "actions": torch.zeros(8, 0, 3)}
    _, state = module.world_model.encode_history(None, ego, None)

    def throttle() -> float:
        with torch.no_grad():
            return module.actor.mean_action(state, ego[:, 0, 0], ego[:, 0, 5:7])[:, 1].mean().item()

    before = throttle()
    for _ in range(10):
        optimizer.zero_grad()
        module.losses(batch)["total"].backward()
        optimizer.step()
    after = throttle()
    if risky:
        assert after < min(before - 0.1, 0.3)
    else:
        assert after > before + 0.2


def test_the_steps_follow_the_scale_preset(tmp_path) -> None:
    for scale, steps in (("smoke", 3), ("laptop", 60)):
        cfg = train_cfg(tmp_path, f"scale={scale}")
        assert cfg.agent.steps == steps == cfg.imagination.steps
        assert cfg.agent.stages[0] == "rawmpc_lit.stages.world_model.world_model_stage"


@pytest.mark.slow
def test_smoke_training_writes_an_actor_that_drives(tmp_path) -> None:
    cfg = train_cfg(tmp_path / "run", "scale=smoke")
    run_dir = run(cfg)
    assert (run_dir / "mbrl.ckpt").exists()
    stages = json.loads((run_dir / "summary.json").read_text())["stages"]
    assert sum(stages["world_model_stage"]["collected"].values()) == cfg.train.budget
    assert stages["train_mbrl"]["steps"] == 3 and np.isfinite(stages["train_mbrl"]["return"])
    agent = build_mbrl(cfg, run_dir)
    assert agent.env_config == {}
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 4})
    obs, info = env.reset(seed=0)
    agent.reset(env)
    for _ in range(5):
        action = agent.act(obs, info)
        assert action.shape == (3,) and np.isfinite(action).all()
        assert ((action >= ACTION_LOW) & (action <= ACTION_HIGH)).all()
        np.testing.assert_array_equal(agent.act(obs, info), action)  # the mean: deterministic
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    env.close()
