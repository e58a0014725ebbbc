"""Cost (Eq. 5-6), argmin predictive control (Eq. 1) and the simulator oracle."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE, crash_env, preset
from omegaconf import OmegaConf

from rawmpc_lit.env import EVENT_TYPES
from rawmpc_lit.env.driving import DEFAULT_EVENT_WEIGHTS
from rawmpc_lit.models import Prediction, WorldModel
from rawmpc_lit.planning import (
    History,
    LearnedPredictor,
    OraclePredictor,
    PredictiveController,
    horizon_weights,
    progress,
    risk_aware_cost,
)
from rawmpc_lit.planning.settings import planner_settings

WEIGHTS = {
    "collision_vehicle": 30.0,
    "collision_static": 30.0,
    "off_road": 10.0,
    "rule_violation": 15.0,
}


def test_horizon_weights_floor_at_one_eighth_from_k4() -> None:
    torch.testing.assert_close(
        horizon_weights(6), torch.tensor([1.0, 0.5, 0.25, 0.125, 0.125, 0.125])
    )


def test_progress_is_the_reduction_of_goal_distance() -> None:
    goal = torch.tensor([[10.0, 0.0]])
    positions = torch.tensor([[[3.0, 0.0], [3.0, 4.0], [10.0, 0.0]]])
    # distances: 10 -> 7 -> sqrt(49 + 16) -> 0
    expected = torch.tensor([[3.0, 7.0 - 65**0.5, 65**0.5]])
    torch.testing.assert_close(progress(goal, positions), expected)


def test_cost_equals_a_hand_computed_value() -> None:
    # One candidate, H = 5, moving 2 m closer to the goal each step; events at steps 2 and 5.
    goal = torch.tensor([[100.0, 0.0]])
    positions = torch.tensor([[[[2.0 * k, 0.0] for k in range(1, 6)]]])
    events = torch.zeros(1, 1, 5, len(EVENT_TYPES))
    events[0, 0, 1, EVENT_TYPES.index("collision_vehicle")] = 0.5
    events[0, 0, 4, EVENT_TYPES.index("off_road")] = 1.0
    cost = risk_aware_cost(goal, positions, events, WEIGHTS)
    eta = [1.0, 0.5, 0.25, 0.125, 0.125]
    by_hand = sum(e * -2.0 for e in eta) + 0.5 * 30.0 * 0.5 + 0.125 * 10.0 * 1.0
    assert cost.total.item() == pytest.approx(by_hand)
    assert cost.terms["progress"].item() == pytest.approx(-2.0 * sum(eta))
    assert cost.terms["collision_vehicle"].item() == pytest.approx(7.5)
    assert cost.terms["off_road"].item() == pytest.approx(1.25)
    assert cost.per_step["off_road"].shape == (1, 1, 5)


def test_missing_event_weight_is_rejected() -> None:
    with pytest.raises(ValueError, match="no cost weight"):
        risk_aware_cost(
            torch.zeros(1, 2), torch.zeros(1, 1, 2, 2), torch.zeros(1, 1, 2, 4), {"off_road": 1.0}
        )


def late_crash_rollout(h: int = 10) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Goal, positions and events of two candidates over ``h`` steps: the first drives 12 m a
    step and hits a barrier at step 5 (and, as the kinematic ego does, drives on through it);
    the second drives 8 m a step and meets nothing."""
    goal = torch.tensor([[1000.0, 0.0]])
    k = torch.arange(1, h + 1, dtype=torch.float32)
    positions = torch.zeros(1, 2, h, 2)
    positions[0, 0, :, 0], positions[0, 1, :, 0] = 12.0 * k, 8.0 * k
    events = torch.zeros(1, 2, h, len(EVENT_TYPES))
    events[0, 0, 4, EVENT_TYPES.index("collision_static")] = 1.0
    return goal, positions, events


def test_terminal_event_stays_once_met_and_stops_the_progress() -> None:
    goal, positions, events = late_crash_rollout()
    eta = horizon_weights(10)
    plain = risk_aware_cost(goal, positions, events, WEIGHTS)
    ended = risk_aware_cost(goal, positions, events, WEIGHTS, terminal=["collision_static"])
    # Plain Eq. 6: the hit costs lambda * eta_5 once, the 12 m steps after it count in full.
    assert plain.terms["collision_static"][0, 0].item() == pytest.approx(30.0 / 8)
    assert plain.terms["progress"][0, 0].item() == pytest.approx(-12.0 * eta.sum().item())
    # Terminal: the hit stays for steps 5..10 and only steps 1..4 make progress.
    assert ended.terms["collision_static"][0, 0].item() == pytest.approx(30.0 * 6 / 8)
    assert ended.terms["progress"][0, 0].item() == pytest.approx(-12.0 * eta[:4].sum().item())
    # The candidate that meets nothing costs the same either way.
    assert ended.total[0, 1].item() == pytest.approx(plain.total[0, 1].item())
    assert plain.total[0].argmin().item() == 0 and ended.total[0].argmin().item() == 1


def test_terminal_probabilities_accumulate_as_survival() -> None:
    goal = torch.tensor([[100.0, 0.0]])
    positions = torch.tensor([[[[2.0 * k, 0.0] for k in range(1, 4)]]])
    events = torch.zeros(1, 1, 3, len(EVENT_TYPES))
    j = EVENT_TYPES.index("collision_vehicle")
    events[0, 0, :, j] = torch.tensor([0.5, 0.5, 0.0])
    cost = risk_aware_cost(goal, positions, events, WEIGHTS, terminal=["collision_vehicle"])
    torch.testing.assert_close(
        cost.per_step["collision_vehicle"][0, 0], 30.0 * torch.tensor([0.5, 0.75, 0.75])
    )
    torch.testing.assert_close(
        cost.per_step["progress"][0, 0], -2.0 * torch.tensor([0.5, 0.25, 0.25])
    )


def test_terminal_cost_bounds_the_plain_one_and_is_unchanged_without_events() -> None:
    torch.manual_seed(0)
    goal = torch.randn(4, 2) * 50
    positions = torch.cumsum(torch.rand(4, 6, 8, 2) * 5, dim=2)
    events = torch.rand(4, 6, 8, len(EVENT_TYPES))
    names = ["collision_vehicle", "collision_static"]
    plain = risk_aware_cost(goal, positions, events, WEIGHTS)
    ended = risk_aware_cost(goal, positions, events, WEIGHTS, terminal=names)
    for name in names:  # F_k >= E_k: an event that ends the route never costs less
        assert (ended.per_step[name] >= plain.per_step[name] - 1e-6).all()
    # progress is shrunk towards zero, never past it or enlarged
    assert (ended.per_step["progress"].abs() <= plain.per_step["progress"].abs() + 1e-6).all()
    assert (ended.per_step["progress"] * plain.per_step["progress"] >= 0).all()
    quiet = torch.zeros_like(events)
    torch.testing.assert_close(
        risk_aware_cost(goal, positions, quiet, WEIGHTS, terminal=names).total,
        risk_aware_cost(goal, positions, quiet, WEIGHTS).total,
    )


def test_unknown_terminal_event_is_rejected() -> None:
    goal, positions, events = late_crash_rollout()
    with pytest.raises(ValueError, match="terminal events"):
        risk_aware_cost(goal, positions, events, WEIGHTS, terminal=["crash"])


class FixedPredictor:
    """A predictor that returns a given rollout (to test the controller alone)."""

    def __init__(self, displacement: torch.Tensor, events: torch.Tensor) -> None:
        self.displacement, self.events = displacement, events

    def predict_candidates(self, context, candidates) -> Prediction:
        shape = self.displacement.shape[:-1]
        return Prediction(self.events, self.displacement, torch.zeros(shape), torch.zeros(shape))

    def goal(self, context) -> torch.Tensor:
        return torch.tensor([[50.0, 0.0]])


def test_argmin_picks_the_candidate_without_events_when_progress_is_equal() -> None:
    n, h = 4, 5
    displacement = torch.tensor([[2.0 * k, 0.0] for k in range(1, h + 1)]).expand(1, n, h, 2)
    events = torch.zeros(1, n, h, len(EVENT_TYPES))
    for risky, event in ((0, "collision_vehicle"), (1, "off_road"), (3, "rule_violation")):
        events[0, risky, 2, EVENT_TYPES.index(event)] = 0.9
    candidates = torch.rand(1, n, h, 3)
    plan = PredictiveController(FixedPredictor(displacement, events), WEIGHTS).plan(
        None, candidates
    )
    assert plan.index.tolist() == [2]
    torch.testing.assert_close(plan.actions, candidates[:, 2])
    assert plan.cost.terms["collision_vehicle"][0].tolist() == pytest.approx(
        [0.25 * 30 * 0.9, 0, 0, 0]
    )


def test_without_action_selection_the_proposal_is_executed() -> None:
    n, h = 3, 4
    displacement = torch.zeros(1, n, h, 2)
    events = torch.zeros(1, n, h, len(EVENT_TYPES))
    events[0, 0, :, 0] = 1.0  # the first proposal is the worst, and still executed
    candidates = torch.rand(1, n, h, 3)
    plan = PredictiveController(
        FixedPredictor(displacement, events), WEIGHTS, action_selection=False
    ).plan(None, candidates)
    assert plan.index.tolist() == [0]
    assert plan.cost.total[0, 0] > plan.cost.total[0, 1]


def test_oracle_reports_the_events_the_simulator_really_produces() -> None:
    env = crash_env(gap=20.0)
    throttle = np.tile([0.0, 1.0, 0.0], (6, 1)).astype(np.float32)
    brake = np.tile([0.0, 0.0, 1.0], (6, 1)).astype(np.float32)
    plans = torch.from_numpy(np.stack([throttle, brake]))[None]
    prediction = OraclePredictor().predict_candidates(env, plans)
    crash = EVENT_TYPES.index("collision_vehicle")
    assert prediction.events[0, 0, :, crash].any()
    assert not prediction.events[0, 1].any()
    # The copies leave the live scenario untouched; executing the plan for real gives the same.
    real = []
    for action in throttle:
        _, _, _, _, info = env.step(action)
        real.append([info["events"][name] for name in EVENT_TYPES])
    np.testing.assert_array_equal(prediction.events[0, 0].numpy(), np.array(real, dtype=np.float32))


def test_oracle_controller_avoids_the_crash() -> None:
    env = crash_env(gap=20.0)
    plans = torch.tensor([[[[0.0, 1.0, 0.0]] * 6, [[0.0, 0.0, 0.6]] * 6]])
    plan = PredictiveController(OraclePredictor(), DEFAULT_EVENT_WEIGHTS).plan(env, plans)
    assert plan.index.tolist() == [1]
    assert plan.cost.terms["collision_vehicle"][0, 0] > 0


def test_learned_predictor_plans_from_a_history() -> None:
    torch.manual_seed(0)
    cfg = preset("smoke")
    history = History(torch.rand(1, 5, *BEV_SHAPE), torch.randn(1, 5, 7), torch.rand(1, 4, 3))
    controller = PredictiveController(LearnedPredictor(WorldModel(cfg)), WEIGHTS)
    plan = controller.plan(history, torch.rand(1, 10, 10, 3))
    assert plan.prediction.events.shape == (1, 10, 10, len(EVENT_TYPES))
    assert 0.0 <= float(plan.prediction.events.min()) and float(plan.prediction.events.max()) <= 1.0
    assert plan.index.item() == int(torch.argmin(plan.cost.total[0]))
    with pytest.raises(ValueError, match=r"\(B, N, H, 3\)"):
        controller.plan(history, torch.rand(10, 10, 3))


def test_planner_config_sets_the_switches_and_checks_candidate_shapes() -> None:
    from hydra import compose, initialize_config_dir

    from rawmpc_lit.paths import CONFIG_DIR

    with initialize_config_dir(config_dir=str(CONFIG_DIR / "planner"), version_base="1.3"):
        cfg = compose(config_name="default", overrides=["horizon=5", "num_candidates=3"])
    n, h = 3, 5
    predictor = FixedPredictor(torch.zeros(1, n, h, 2), torch.zeros(1, n, h, len(EVENT_TYPES)))
    controller = PredictiveController.from_config(predictor, cfg)
    assert (controller.horizon, controller.num_candidates, controller.action_selection) == (
        5,
        3,
        True,
    )
    assert controller.plan(None, torch.rand(1, n, h, 3)).index.shape == (1,)
    with pytest.raises(ValueError, match="N=3 candidates of H=5"):
        controller.plan(None, torch.rand(1, 4, h, 3))


def test_planner_config_names_the_events_that_end_a_route() -> None:
    from hydra import compose, initialize_config_dir

    from rawmpc_lit.paths import CONFIG_DIR

    overrides = ["terminal_events=[collision_vehicle,collision_static]"]
    with initialize_config_dir(config_dir=str(CONFIG_DIR / "planner"), version_base="1.3"):
        paper = compose(config_name="default", overrides=["num_candidates=2"])
        ended = compose(config_name="default", overrides=["num_candidates=2", *overrides])
    goal, positions, events = late_crash_rollout()
    predictor = FixedPredictor(positions, events)
    predictor.goal = lambda context: goal
    candidates = torch.rand(1, 2, 10, 3)
    assert PredictiveController.from_config(predictor, paper).plan(None, candidates).index == 0
    assert PredictiveController.from_config(predictor, ended).plan(None, candidates).index == 1


def test_planner_settings_complete_a_run_config_from_before_our_options() -> None:
    old = {"horizon": 5, "num_candidates": 3, "action_selection": False, "event_weights": {}}
    settings = planner_settings(OmegaConf.create(old), map_check=True)
    assert (settings["horizon"], settings["action_selection"]) == (5, False)  # the run's own
    assert settings["map_check"] is True  # the override
    assert settings["vehicle_check"] is False and settings["kinematic_ego"] is False
    assert settings["terminal_events"] == [] and settings["calibrated_events"] is False
    assert (settings["random_candidates"], settings["proposal_temperature"]) == (0, 1.0)
    with pytest.raises(ValueError, match=r"unknown planner options \['map_chek'\]"):
        planner_settings(old, map_chek=True)


def test_learned_predictor_can_decode_the_predicted_segmentation() -> None:
    cfg = preset("smoke")
    history = History(torch.rand(1, 5, *BEV_SHAPE), torch.randn(1, 5, 7), torch.rand(1, 4, 3))
    prediction = LearnedPredictor(WorldModel(cfg), masks=True).predict_candidates(
        history, torch.rand(1, 2, 3, 3)
    )
    assert prediction.seg_logits.shape == (1, 2, 3, 6, 64, 64)
