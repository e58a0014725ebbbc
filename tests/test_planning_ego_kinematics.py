"""The ego's motion from its known kinematics: the simulator's own ego on random candidates, in
both weathers; a known braking answer; and an agent that plans with it once it knows the
scenario."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import preset

from rawmpc_lit.agents.rawmpc import PlanningAgent, random_proposals
from rawmpc_lit.env import make_env
from rawmpc_lit.env.driving import DEFAULT_EVENT_WEIGHTS
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.planning.predictors import OraclePredictor


def random_plans(rng: np.random.Generator, n: int, horizon: int) -> np.ndarray:
    """Candidates with steering, throttle and (half of the time) brake, first a full brake."""
    steer = rng.uniform(-0.15, 0.15, (n, horizon, 1))
    throttle = rng.uniform(0.0, 1.0, (n, horizon, 1))
    brake = rng.uniform(0.0, 1.0, (n, horizon, 1)) * (rng.uniform(size=(n, horizon, 1)) < 0.5)
    plans = np.concatenate([steer, throttle, brake], axis=-1).astype(np.float32)
    plans[0] = [0.0, 0.0, 1.0]
    return plans


@pytest.mark.parametrize("weather", ["sunny", "rainy"])
def test_the_kinematics_move_the_ego_as_the_simulator_does(weather: str) -> None:
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 0, "weather": weather})
    obs, _ = env.reset(seed=0)
    kinematics = EgoKinematics.of(env)
    assert kinematics.friction == (1.0 if weather == "sunny" else 0.6)
    plans = torch.from_numpy(random_plans(np.random.default_rng(0), 6, 10))[None]
    simulated = OraclePredictor().predict_candidates(env, plans)
    displacement, heading, speed = kinematics.rollout(torch.tensor([float(obs["ego"][0])]), plans)
    torch.testing.assert_close(displacement, simulated.displacement, atol=1e-3, rtol=0)
    torch.testing.assert_close(heading, simulated.heading_change, atol=1e-5, rtol=0)
    torch.testing.assert_close(speed, simulated.speed, atol=1e-3, rtol=0)
    assert speed.min() >= 0.0 and (speed[0, 0].diff() <= 0.0).all()  # brakes, never reverses
    env.close()


def test_a_full_brake_from_10_m_s_stops_the_ego_6_76_m_on() -> None:
    """5 frames of 0.1 s a step at 8 m/s^2, each moving at the speed before it: 10, 9.2, ..., 6.8
    (4.2 m), then 6, ..., 2.8 (2.2 m), then 2, 1.2, 0.4 and stopped (0.36 m)."""
    kinematics = EgoKinematics(3.0, 8.0, np.pi / 4, 1.0, frame_seconds=0.1, frames_per_step=5)
    brake = torch.tensor([0.0, 0.0, 1.0]).expand(1, 1, 3, 3)
    displacement, heading, speed = kinematics.rollout(torch.tensor([10.0]), brake)
    torch.testing.assert_close(displacement[0, 0, :, 0], torch.tensor([4.2, 6.4, 6.76]))
    assert speed[0, 0].tolist() == pytest.approx([6.0, 2.0, 0.0], abs=1e-5)
    assert displacement[..., 1].abs().max() == 0.0 and heading.abs().max() == 0.0


def test_an_agent_plans_with_the_kinematics_of_the_scenario_it_is_reset_with() -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    agent = PlanningAgent(
        model, random_proposals(4, 3, seed=0), DEFAULT_EVENT_WEIGHTS, 3, 4, kinematic_ego=True
    )
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 2})
    obs, info = env.reset(seed=0)
    with pytest.raises(RuntimeError, match="reset the agent with its env"):
        agent.act(obs, info)
    agent.reset(env.unwrapped)
    agent.act(obs, info)
    plan = agent.last_plan
    displacement, heading, speed = EgoKinematics.of(env).rollout(
        torch.tensor([float(obs["ego"][0])]), plan.candidates
    )
    torch.testing.assert_close(plan.prediction.displacement, displacement)
    torch.testing.assert_close(plan.prediction.heading_change, heading)
    torch.testing.assert_close(plan.prediction.speed, speed)
    env.close()
