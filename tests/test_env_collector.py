"""The parallel collector: worker processes step the scenarios; episodes reset by themselves."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import BEV_SHAPE

from rawmpc_lit.env import EVENT_TYPES
from rawmpc_lit.env.collector import (
    ParallelCollector,
    constant_policy,
    expert_policy,
    scenario_per_env,
    worker_layout,
)
from rawmpc_lit.env.raster import OBSTACLE


def test_collects_batched_steps_across_workers_and_resets_episodes() -> None:
    config = {"expert_in_info": True, "time_limit": 2.0, "vehicles_count": 6}
    with ParallelCollector(
        "rawmpc/highway-v0", config, num_workers=2, envs_per_worker=2, seed=3
    ) as c:
        assert c.num_envs == 4
        rollout = c.collect(expert_policy, 6)
    assert rollout.obs["bev"].shape == (6, 4, *BEV_SHAPE)
    assert rollout.obs["ego"].shape == (6, 4, 7)
    assert rollout.actions.shape == (6, 4, 3) and rollout.events.shape == (6, 4, len(EVENT_TYPES))
    # 2 s at 2 Hz: every env truncates at its 4th step, then starts a new episode.
    np.testing.assert_array_equal(rollout.truncated[3], True)
    assert not rollout.truncated[[0, 1, 2, 4, 5]].any()
    assert len(rollout.episode_returns) == 4
    assert rollout.obs["ego"][4, :, 1].max() == 0.0  # back at the start of a route
    assert rollout.num_steps == 24
    # Envs are seeded apart: their first frames differ.
    first = rollout.obs["bev"][0]
    assert not np.array_equal(first[0], first[1]) and not np.array_equal(first[1], first[2])


def test_events_reach_the_collector_even_on_the_final_step() -> None:
    config = {"vehicles_count": 0, "terminate_on_collision": True}
    steer_off = constant_policy(np.array([0.4, 0.0, 0.0]))
    with ParallelCollector("rawmpc/highway-v0", config, num_workers=1, envs_per_worker=1) as c:
        rollout = c.collect(steer_off, 12)
    off_road = rollout.events[:, 0, EVENT_TYPES.index("off_road")]
    assert off_road.any()
    assert rollout.terminated[:, 0].any()  # off the road for too long ends the episode
    last = int(np.flatnonzero(rollout.terminated[:, 0])[0])
    assert off_road[last] == 1.0


def test_expert_policy_needs_the_expert_in_info() -> None:
    with pytest.raises(KeyError, match="expert_in_info"):
        expert_policy({"ego": np.zeros((1, 7))}, {})


def test_scenarios_are_dealt_to_the_envs_in_turn() -> None:
    a, b, c = ("a", {}), ("b", {"x": 1}), ("c", {})
    assert scenario_per_env([a], 3) == [a, a, a]
    assert scenario_per_env([a, b, c], 4) == [a, b, c, a]
    with pytest.raises(ValueError, match="3 scenarios need at least as many envs, got 2"):
        scenario_per_env([a, b, c], 2)


def test_the_envs_are_shared_out_evenly_among_at_most_the_workers_asked_for() -> None:
    assert worker_layout(2, 2) == (2, 1)
    assert worker_layout(2, 1) == (1, 2)
    assert worker_layout(4, 3) == (2, 2)  # 3 workers cannot share 4 envs evenly
    assert worker_layout(6, 4) == (3, 2)
    assert worker_layout(3, 8) == (3, 1)  # never more workers than envs
    for bad in ((0, 1), (2, 0), (2, -1)):
        with pytest.raises(ValueError, match=">= 1"):
            worker_layout(*bad)


def test_the_workers_change_how_fast_envs_step_not_what_they_collect() -> None:
    config = {"expert_in_info": True, "vehicles_count": 8}
    rollouts = []
    for workers, per_worker in ((1, 4), (2, 2)):
        with ParallelCollector("rawmpc/highway-v0", config, workers, per_worker, seed=5) as c:
            rollouts.append(c.collect(expert_policy, 8))
    one, two = rollouts
    for key in ("bev", "ego"):
        np.testing.assert_array_equal(one.obs[key], two.obs[key])
    np.testing.assert_array_equal(one.actions, two.actions)
    np.testing.assert_array_equal(one.events, two.events)


def test_extra_scenarios_alternate_over_the_batch() -> None:
    zone = ("rawmpc/construction-zone-v0", {"expert_in_info": True})
    config = {"expert_in_info": True}
    with ParallelCollector(
        "rawmpc/highway-v0", config, num_workers=2, envs_per_worker=2, extra_scenarios=[zone]
    ) as c:
        assert c.scenarios == ["rawmpc/highway-v0", "rawmpc/construction-zone-v0"] * 2
        rollout = c.collect(expert_policy, 30)
    # Only the construction zone has barriers, and its expert reaches them within 15 s.
    barriers = (rollout.obs["seg"] == OBSTACLE).any(axis=(0, 2, 3))
    assert barriers.tolist() == [False, True, False, True]


def test_bad_sizes_are_rejected() -> None:
    with pytest.raises(ValueError, match="num_workers"):
        ParallelCollector("rawmpc/highway-v0", envs_per_worker=0)
    with pytest.raises(ValueError, match="2 scenarios need at least as many envs, got 1"):
        ParallelCollector(
            "rawmpc/highway-v0",
            num_workers=1,
            envs_per_worker=1,
            extra_scenarios=[("rawmpc/construction-zone-v0", {})],
        )
    with (
        pytest.raises(ValueError, match="steps"),
        ParallelCollector("rawmpc/highway-v0", num_workers=1, envs_per_worker=1) as c,
    ):
        c.collect(expert_policy, 0)


def test_the_observation_that_ends_an_episode_is_kept() -> None:
    config = {"expert_in_info": True, "time_limit": 1.5, "vehicles_count": 0}
    with ParallelCollector("rawmpc/highway-v0", config, num_workers=1, envs_per_worker=2) as c:
        rollout = c.collect(expert_policy, 4)
    assert set(rollout.final_obs) == {(2, 0), (2, 1)}  # 1.5 s at 2 Hz: the third step ends both
    final = rollout.final_obs[(2, 0)]
    assert final["ego"][1] > rollout.obs["ego"][2, 0, 1]  # it lies beyond the last stored frame
    assert rollout.obs["ego"][3, 0, 1] == 0.0  # and the next frame starts a new route


class BranchingPolicy:
    """Drives a constant action and, at step 0, asks for a branch of env 0 under ``plan``."""

    def __init__(self, action: np.ndarray, plan: np.ndarray) -> None:
        self.action, self.plan, self.calls = action, plan, 0
        self.branch_requests: dict[int, np.ndarray] = {}

    def __call__(self, obs, info) -> np.ndarray:
        self.branch_requests = {0: self.plan} if self.calls == 0 else {}
        self.calls += 1
        return np.broadcast_to(self.action, (len(obs["ego"]), 3)).copy()


def test_a_branch_repeats_what_its_env_does_under_the_same_plan_and_leaves_it_alone() -> None:
    config = {"vehicles_count": 8}
    action = np.array([0.0, 0.6, 0.0], np.float32)
    same = BranchingPolicy(action, np.tile(action, (3, 1)))
    swerve = BranchingPolicy(action, np.tile(np.array([0.3, 1.0, 0.0], np.float32), (3, 1)))
    rollouts = []
    for policy in (same, constant_policy(action), swerve):
        with ParallelCollector(
            "rawmpc/highway-v0", config, num_workers=2, envs_per_worker=1, seed=5
        ) as c:
            rollouts.append(c.collect(policy, 4))
    with_branch, without, swerved = rollouts
    (branch,) = with_branch.branches
    assert (branch.t, branch.env) == (0, 0) and branch.actions.shape == (3, 3)
    assert with_branch.branch_steps == 3 and with_branch.num_steps == 8
    # The fork carries the traffic's random state: the same plan gives the same frames.
    for key in ("bev", "ego"):
        np.testing.assert_array_equal(branch.obs[key], with_branch.obs[key][1:4, 0])
        np.testing.assert_array_equal(with_branch.obs[key], without.obs[key])
    np.testing.assert_array_equal(branch.events, with_branch.events[0:3, 0])
    # Another plan leads elsewhere, and the batch still drives on as if none had run.
    (other,) = swerved.branches
    assert np.abs(other.obs["ego"][-1] - branch.obs["ego"][-1]).max() > 0.1
    np.testing.assert_array_equal(swerved.obs["bev"], without.obs["bev"])
