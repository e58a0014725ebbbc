"""The learning baselines (``agent=bc``, ``agent=ppo``): RaWMPC's sample budget, artifacts that
load and drive, BC regresses the expert, PPO sees only ``bev`` and ``ego``."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE
from hydra import compose, initialize_config_dir
from hydra.utils import get_method

from rawmpc_lit.agents.bc import BCModule, collect_expert_frames, frame_loader, noisy_expert
from rawmpc_lit.agents.ppo import PolicyObservation, rollout_sizes, training_envs
from rawmpc_lit.env import ACTION_HIGH, ACTION_LOW, make_env
from rawmpc_lit.env.raster import BEV_CHANNELS
from rawmpc_lit.paths import CONFIG_DIR
from rawmpc_lit.train import run


@pytest.fixture(autouse=True)
def one_torch_thread() -> Iterator[None]:
    """The CI box's 2 cores are shared: intra-op threads spin against other work (~8x slower)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def smoke_cfg(run_dir: Path, agent: str, *overrides: str):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(
            config_name="train",
            overrides=[
                "scale=smoke",
                f"run_dir={run_dir}",
                "train.workers=1",
                f"agent={agent}",
                *overrides,
            ],
        )


def drive(agent, steps: int = 5) -> int:
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 4, **agent.env_config})
    obs, info = env.reset(seed=0)
    agent.reset(env)
    taken = 0
    while taken < steps:
        action = agent.act(obs, info)
        assert action.shape == (3,) and action.dtype == np.float32
        assert np.isfinite(action).all()
        assert (ACTION_LOW <= action).all() and (action <= ACTION_HIGH).all()
        obs, _, terminated, truncated, info = env.step(action)
        taken += 1
        if terminated or truncated:
            break
    env.close()
    return taken


def train_and_build(tmp_path: Path, agent: str):
    cfg = smoke_cfg(tmp_path / agent, agent)
    run_dir = run(cfg)
    summary = json.loads((run_dir / "summary.json").read_text())
    return cfg, run_dir, summary, get_method(cfg.agent.build)(cfg, run_dir)


def test_bc_trains_at_smoke_scale_on_the_budget_and_drives(tmp_path) -> None:
    cfg, run_dir, summary, agent = train_and_build(tmp_path, "bc")
    assert (run_dir / "bc.ckpt").exists()
    stats = summary["stages"]["train_bc"]
    assert stats["collected"] == cfg.train.budget == 160
    assert stats["steps"] == cfg.train.epochs * cfg.train.steps_per_epoch
    assert np.isfinite(stats["loss"])
    assert drive(agent) >= 3


def test_ppo_trains_at_smoke_scale_on_the_budget_and_drives(tmp_path) -> None:
    cfg, run_dir, summary, agent = train_and_build(tmp_path, "ppo")
    assert (run_dir / "ppo.zip").exists() and not (run_dir / "ppo.part.zip").exists()
    stats = summary["stages"]["train_ppo"]
    assert stats["timesteps"] == cfg.train.budget == 160
    assert (run_dir / "logs" / "train_ppo" / "ppo" / "metrics.csv").exists()
    assert drive(agent) >= 3
    # Deterministic: the same observation gives the same action.
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 4})
    obs, info = env.reset(seed=1)
    np.testing.assert_array_equal(agent.act(obs, info), agent.act(obs, info))
    env.close()


def test_bc_regresses_the_expert_actions() -> None:
    data = collect_expert_frames("rawmpc/highway-v0", {"vehicles_count": 6}, 48, 2, 1, seed=0)
    assert data["bev"].shape == (48, *BEV_SHAPE) and data["expert"].shape == (48, 3)
    bev, ego = torch.from_numpy(data["bev"]).float(), torch.from_numpy(data["ego"])
    labels = torch.from_numpy(data["expert"])

    def mse(module: BCModule) -> float:
        with torch.no_grad():
            return float(torch.nn.functional.mse_loss(module.policy(bev, ego), labels))

    torch.manual_seed(0)
    module = BCModule(features=64, lr=2e-3)
    before = mse(module)
    trainer = L.Trainer(
        accelerator="cpu",
        max_epochs=1,
        max_steps=300,
        logger=False,
        enable_checkpointing=False,
        enable_model_summary=False,
        enable_progress_bar=False,
    )
    trainer.fit(module, frame_loader(data, 300, 16))
    after = mse(module)
    assert after < 0.25 * before, (before, after)
    # Not just the labels' mean: it fits the state-dependent part of the expert's actions too.
    constant = float(((labels - labels.mean(0)) ** 2).mean())
    assert after < 0.5 * constant, (constant, after)


def test_bc_collects_the_expert_in_every_training_scenario() -> None:
    zone = ("rawmpc/construction-zone-v0", {})
    data = collect_expert_frames("rawmpc/highway-v0", {}, 60, 2, 1, seed=0, extra_scenarios=[zone])
    # One worker steps a highway env and a construction-zone one in turn: frames alternate.
    barriers = data["bev"][:, BEV_CHANNELS.index("obstacles")].any(axis=(1, 2))
    assert not barriers[0::2].any() and barriers[1::2].any()


def test_ppo_steps_every_training_scenario(tmp_path) -> None:
    mixed = ("train.extra_scenarios=[construction_zone]",)
    envs = training_envs(smoke_cfg(tmp_path, "ppo", "train.workers=2", *mixed))
    try:
        ids = [spec.id for spec in envs.get_attr("spec")]
    finally:
        envs.close()
    assert ids == ["rawmpc/highway-v0", "rawmpc/construction-zone-v0"]
    with pytest.raises(ValueError, match="2 scenarios need at least as many envs, got 1"):
        training_envs(smoke_cfg(tmp_path, "ppo", "train.envs=1", *mixed))


def test_ppo_rewards_weigh_events_by_the_planners_lambdas(tmp_path) -> None:
    for planner, collision in (("default", 30.0), ("highway_scale", 90.0)):
        envs = training_envs(smoke_cfg(tmp_path, "ppo", f"planner={planner}"))
        try:
            weights = [env.unwrapped.config["event_weights"] for env in envs.envs]
        finally:
            envs.close()
        assert [w["collision_vehicle"] for w in weights] == [collision, collision]
        assert weights[0]["off_road"] == collision / 3


def test_ppo_envs_step_alike_in_one_process_and_in_one_per_env(tmp_path) -> None:
    observed = []
    for workers in (1, 2):
        envs = training_envs(smoke_cfg(tmp_path, "ppo", f"train.workers={workers}"))
        try:
            assert type(envs).__name__ == ("DummyVecEnv" if workers == 1 else "SubprocVecEnv")
            steps = [envs.reset()]
            for _ in range(4):
                steps.append(envs.step(np.tile([[0.1, 0.6, 0.0]], (2, 1)).astype(np.float32))[0])
            observed.append(steps)
        finally:
            envs.close()
    for one, two in zip(*observed, strict=True):
        for key in one:
            np.testing.assert_array_equal(one[key], two[key])


def test_noisy_expert_executes_noise_but_labels_the_clean_action() -> None:
    labels: list[np.ndarray] = []
    policy = noisy_expert(0.2, 0.2, np.random.default_rng(0), labels)
    expert = np.array([[0.0, 0.5, 0.0], [0.99, 0.0, 0.3]], dtype=np.float32)
    executed = policy({"ego": np.zeros((2, 7))}, {"expert_action": expert})
    np.testing.assert_array_equal(labels[0], expert)
    assert not np.allclose(executed[:, :2], expert[:, :2])
    np.testing.assert_array_equal(executed[:, 2], expert[:, 2])  # brake is not perturbed
    assert (ACTION_LOW <= executed).all() and (executed <= ACTION_HIGH).all()
    with pytest.raises(KeyError, match="expert_in_info"):
        policy({"ego": np.zeros((2, 7))}, {})


def test_policy_observation_drops_seg_and_keeps_shapes() -> None:
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 4})
    wrapped = PolicyObservation(env)
    assert set(wrapped.observation_space.spaces) == {"bev", "ego"}
    for key in ("bev", "ego"):
        assert wrapped.observation_space[key] == env.observation_space[key]
    obs, _ = wrapped.reset(seed=0)
    step_obs = wrapped.step(np.zeros(3, dtype=np.float32))[0]
    for o in (obs, step_obs):
        assert set(o) == {"bev", "ego"}
        assert o["bev"].shape == BEV_SHAPE and o["bev"].dtype == np.float32
        assert o["ego"].shape == (7,) and o["ego"].dtype == np.float32
        assert wrapped.observation_space.contains(o)
    wrapped.close()


@pytest.mark.parametrize(
    ("budget", "n_steps", "n_envs", "expected"),
    [
        (160, 256, 1, (160, 160)),  # one rollout, shrunk to the budget
        (3000, 256, 2, (250, 3000)),  # 6 rollouts of 250 x 2 fill it exactly
        (200_000, 2048, 16, (1785, 199_920)),  # 7 rollouts of 1785 x 16
        (7, 4, 2, (3, 6)),  # one rollout of 3 x 2; a 4th step per env would exceed it
    ],
)
def test_rollout_sizes_never_exceed_the_budget(
    budget: int, n_steps: int, n_envs: int, expected: tuple[int, int]
) -> None:
    steps, total = rollout_sizes(budget, n_steps, n_envs)
    assert (steps, total) == expected
    assert 1 <= steps <= n_steps
    assert total % (steps * n_envs) == 0
    assert budget - steps * n_envs < total <= budget


def test_rollout_sizes_reject_a_budget_below_one_step_per_env() -> None:
    with pytest.raises(ValueError, match="budget"):
        rollout_sizes(3, 256, 4)
