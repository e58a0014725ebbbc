"""The proposer's pseudo-labels: candidates ranked by the world model's cost, labelled once,
and a killed labelling that goes on where it stopped."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE, WEIGHTS, buffer, world_model

from rawmpc_lit.env.raster import DEFAULT_SENSOR
from rawmpc_lit.lit import labelling
from rawmpc_lit.lit.labelling import LABEL_CHUNK, label_states, ranked_candidates, save_whole
from rawmpc_lit.planning.checked import world_model_predictor
from rawmpc_lit.planning.controller import PredictiveController
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.planning.map_check import StaticMapCheck
from rawmpc_lit.planning.predictors import History
from rawmpc_lit.planning.vehicle_check import VehicleCheck

CHECKS = {
    "plain": (),
    "map_check": (StaticMapCheck(DEFAULT_SENSOR),),
    "both_checks": (StaticMapCheck(DEFAULT_SENSOR), VehicleCheck(DEFAULT_SENSOR, 0.5)),
}


@pytest.mark.parametrize("terminal", [(), ("collision_vehicle",)], ids=["", "terminal"])
@pytest.mark.parametrize("checks", CHECKS.values(), ids=CHECKS.keys())
def test_candidates_are_ranked_by_the_cost_the_agent_plans_with(checks, terminal) -> None:
    """The labels' ranking is the agent's decision: the controller the agent plans with (its
    path checks and route-ending events included) scores the same candidates, its argmin is the
    cheapest label, and the labels are all its candidates in the order of its costs."""
    model, h = world_model(), 5
    torch.manual_seed(1)
    history = History(torch.rand(2, h, *BEV_SHAPE), torch.randn(2, h, 7), torch.rand(2, h - 1, 3))
    candidates = torch.rand(2, 12, 3, 3)
    plans, costs = ranked_candidates(
        model, WEIGHTS, history, candidates, checks, terminal_events=terminal
    )
    agent = PredictiveController(
        world_model_predictor(model, checks), WEIGHTS, terminal_events=terminal
    )
    plan = agent.plan(history, candidates)
    torch.testing.assert_close(plans[:, 0], plan.actions)
    for b in range(2):
        order = plan.cost.total[b].argsort()
        torch.testing.assert_close(plans[b], candidates[b, order])
        torch.testing.assert_close(costs[b], plan.cost.total[b, order])
    assert (costs.diff(dim=1) >= 0).all()
    assert not plans.is_inference() and not costs.is_inference()


def test_kinematic_labels_rank_by_the_ego_motion_the_kinematics_give() -> None:
    """With no event weight the cost is progress alone, and from 20 m/s towards a goal straight
    ahead the kinematics move a candidate the farther the more throttle it holds: the cheapest is
    full throttle and the three costliest the three gentlest, whatever motion the untrained model
    predicts."""
    model, h = world_model(), 5
    ego = torch.zeros(1, h, 7)
    ego[..., 0], ego[..., 5] = 20.0, 500.0  # speed [m/s], goal 500 m ahead
    history = History(torch.rand(1, h, *BEV_SHAPE), ego, torch.zeros(1, h - 1, 3))
    order = torch.randperm(8, generator=torch.Generator().manual_seed(0))
    throttle = torch.linspace(0.0, 1.0, 8)[order]
    candidates = torch.zeros(1, 8, 3, 3)
    candidates[..., 1] = throttle[None, :, None]
    kinematics = EgoKinematics(3.0, 8.0, np.pi / 4, 1.0, frame_seconds=0.1, frames_per_step=5)
    no_risk = dict.fromkeys(WEIGHTS, 0.0)
    plans, _ = ranked_candidates(model, no_risk, history, candidates, kinematics=kinematics)
    torch.testing.assert_close(plans[0, :, 0, 1], torch.linspace(1.0, 0.0, 8))


def test_labelled_states_shapes_and_expert_plans_are_the_executed_actions() -> None:
    model, data = world_model(), buffer()
    labels = label_states(model, WEIGHTS, data, 20, 3, num_samples=6, progress=False)
    assert set(labels) == {"frame", "plans", "costs"} and labels["frame"].shape == (20,)
    assert labels["plans"].shape == (20, 6, 3, 3) and labels["costs"].shape == (20, 6)
    assert (labels["costs"].diff(dim=1) >= 0).all()  # cheapest first
    assert labels["plans"][..., 0].abs().max() <= 1 and labels["plans"][..., 1:].min() >= 0
    assert 0 <= labels["frame"].min() and labels["frame"].max() < len(data)
    # The frames are the buffer's observations of those slots, as a sampled window holds them.
    window = data.sample(4, 5, np.random.default_rng(1), padded_history=5)
    np.testing.assert_array_equal(window["bev"].half().numpy(), data.bev[window["slot"].numpy()])

    # Expert: the executed actions from each warm-up frame on (episode 0's are (0, t/20, 0)).
    expert = label_states(model, WEIGHTS, data, 10, 3, supervision="expert", progress=False)
    assert set(expert) == {"frame", "plans"} and expert["plans"].shape == (10, 1, 3, 3)
    frame = expert["frame"].numpy()
    assert data.warmup[frame].all()
    np.testing.assert_array_equal(
        expert["plans"][:, 0].numpy(), data.actions[frame[:, None] + np.arange(3)]
    )
    again = label_states(model, WEIGHTS, data, 20, 3, num_samples=6, progress=False)
    torch.testing.assert_close(again, labels)  # the seed fixes them
    other = label_states(model, WEIGHTS, data, 20, 3, num_samples=6, progress=False, seed=1)
    assert not torch.equal(other["plans"], labels["plans"])


def test_label_errors() -> None:
    with pytest.raises(ValueError, match="supervision"):
        label_states(world_model(), WEIGHTS, buffer(), 4, 3, supervision="teacher")
    with pytest.raises(ValueError, match="states"):
        label_states(world_model(), WEIGHTS, buffer(), 0, 3)
    with pytest.raises(ValueError, match="num_samples"):
        label_states(world_model(), WEIGHTS, buffer(), 4, 3, num_samples=0)


def test_a_killed_labelling_goes_on_from_its_saved_chunks_and_ends_as_one_run_through(
    tmp_path, monkeypatch
) -> None:
    """Five chunks, progress saved after every one (``SAVE_EVERY`` 1); the ranking fails in the
    fourth. The labelling run again from the saved file ranks the last two chunks only, and its
    labels are those of a labelling never killed."""
    model, data, states = world_model(), buffer(), 5 * LABEL_CHUNK - 3
    partial = tmp_path / "labels.partial.pt"
    whole = label_states(model, WEIGHTS, data, states, 3, num_samples=6, progress=False)
    monkeypatch.setattr(labelling, "SAVE_EVERY", 1)
    real, calls = labelling.ranked_candidates, []

    def failing_in_the_fourth(*args, **kwargs):
        calls.append(1)
        if len(calls) == 4:
            raise RuntimeError("killed")
        return real(*args, **kwargs)

    monkeypatch.setattr(labelling, "ranked_candidates", failing_in_the_fourth)
    with pytest.raises(RuntimeError, match="killed"):
        label_states(
            model, WEIGHTS, data, states, 3, num_samples=6, progress=False, partial=partial
        )
    assert len(torch.load(partial, weights_only=True)) == 3
    calls.clear()
    resumed = label_states(
        model, WEIGHTS, data, states, 3, num_samples=6, progress=False, partial=partial
    )
    assert len(calls) == 2
    torch.testing.assert_close(resumed, whole)


def test_a_whole_save_leaves_the_old_file_when_killed(tmp_path, monkeypatch) -> None:
    path = tmp_path / "labels.pt"
    save_whole({"a": torch.ones(2)}, path)

    def killed(value, file):
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", killed)
    with pytest.raises(KeyboardInterrupt):
        save_whole({"a": torch.zeros(2)}, path)
    torch.testing.assert_close(torch.load(path, weights_only=True), {"a": torch.ones(2)})
