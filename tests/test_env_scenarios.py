"""Every scenario resets, steps, passes gymnasium's checker and is determined by its seed."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from helpers import BEV_SHAPE

from rawmpc_lit.env import EGO_FEATURES, EVENT_TYPES, SCENARIOS, SEG_CLASSES, make_env

IDS = sorted(SCENARIOS)


def rollout(env_id: str, seed: int, steps: int, config=None) -> list[dict]:
    env = make_env(env_id, {"expert_in_info": True, **(config or {})})
    obs, info = env.reset(seed=seed)
    frames = [obs]
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(info["expert_action"])
        frames.append(obs)
        if terminated or truncated:
            break
    env.close()
    return frames


@pytest.mark.parametrize("env_id", IDS)
def test_resets_and_steps(env_id: str) -> None:
    env = make_env(env_id)
    obs, info = env.reset(seed=3)
    assert obs["bev"].shape == BEV_SHAPE and obs["bev"].dtype == np.float32
    assert obs["seg"].shape == (64, 64) and obs["seg"].max() < len(SEG_CLASSES)
    assert obs["ego"].shape == (len(EGO_FEATURES),)
    assert (obs["seg"] == SEG_CLASSES.index("ego")).any()
    assert info["route_length"] > 0 and info["route_progress"] == 0.0
    progress = 0.0
    for _ in range(6):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert set(info["events"]) == set(EVENT_TYPES)
        assert info["route_progress"] >= progress
        progress = info["route_progress"]
        assert np.isfinite(reward)
        if terminated or truncated:
            break
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_env_checker(env_id: str) -> None:
    env = make_env(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_observations(env_id: str) -> None:
    first, second = rollout(env_id, 7, 8), rollout(env_id, 7, 8)
    assert len(first) == len(second)
    for a, b in zip(first, second, strict=True):
        for key in a:
            np.testing.assert_array_equal(a[key], b[key])
    other = rollout(env_id, 8, 8)
    assert any(not np.array_equal(a["bev"], b["bev"]) for a, b in zip(first, other, strict=False))


def test_rainy_runs_are_determined_by_their_seed_too() -> None:
    first = rollout("rawmpc/highway-v0", 1, 4, {"weather": "rainy"})
    second = rollout("rawmpc/highway-v0", 1, 4, {"weather": "rainy"})
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a["bev"], b["bev"])


def test_route_completion_ends_the_episode() -> None:
    env = make_env("rawmpc/highway-v0", {"expert_in_info": True, "route_length": 60.0})
    _, info = env.reset(seed=0)
    for _ in range(20):
        _, _, terminated, truncated, info = env.step(info["expert_action"])
        if terminated or truncated:
            break
    assert terminated and info["termination"] == "route_completed"
    assert info["route_completion"] == pytest.approx(1.0)
    assert info["is_success"]


def test_time_limit_truncates() -> None:
    env = make_env("rawmpc/highway-v0", {"time_limit": 1.5, "vehicles_count": 0})
    env.reset(seed=0)
    results = [env.step(np.zeros(3)) for _ in range(3)]
    assert [r[3] for r in results] == [False, False, True]
    assert results[-1][4]["termination"] is None


def test_ego_vector_is_in_the_route_frame() -> None:
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 0})
    obs, info = env.reset(seed=0)
    speed, x, y, heading, yaw_rate, goal_dx, goal_dy = obs["ego"]
    assert (x, y, heading, yaw_rate) == (0.0, 0.0, 0.0, 0.0)
    assert goal_dx == pytest.approx(info["route_length"], abs=1e-3) and goal_dy == pytest.approx(
        0.0
    )
    obs, *_ = env.step(np.zeros(3))
    assert obs["ego"][1] == pytest.approx(speed * 0.5, rel=1e-5)  # 0.5 s at constant speed
    assert obs["ego"][5] == pytest.approx(info["route_length"] - speed * 0.5, rel=1e-4)


def test_unknown_config_keys_and_scenarios_are_rejected() -> None:
    with pytest.raises(ValueError, match="unknown config keys"):
        make_env("rawmpc/highway-v0", {"lanes": 3})
    with pytest.raises(ValueError, match="unknown scenario"):
        make_env("rawmpc/nowhere-v0")


def test_merge_and_roundabout_accept_continuous_actions_unlike_highway_env() -> None:
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers highway-env's ids)

    for raw_id in ("merge-v0", "roundabout-v0"):
        with pytest.raises(ValueError, match="truth value"):
            # highway-env resets in its constructor, and its info computes the broken reward terms
            gym.make(raw_id, config={"action": {"type": "ContinuousAction"}})
    for env_id in ("rawmpc/merge-v0", "rawmpc/roundabout-v0"):
        env = make_env(env_id)
        env.reset(seed=0)
        env.step(np.array([0.0, 0.2, 0.0]))


def test_scenarios_do_not_leak_into_each_other() -> None:
    from highway_env.vehicle.behavior import IDMVehicle

    before = (IDMVehicle.DISTANCE_WANTED, IDMVehicle.COMFORT_ACC_MAX, IDMVehicle.COMFORT_ACC_MIN)
    first = rollout("rawmpc/highway-v0", 5, 6)
    make_env("rawmpc/intersection-v0").reset(seed=0)  # highway-env retunes its traffic class here
    assert (
        IDMVehicle.DISTANCE_WANTED,
        IDMVehicle.COMFORT_ACC_MAX,
        IDMVehicle.COMFORT_ACC_MIN,
    ) == before
    second = rollout("rawmpc/highway-v0", 5, 6)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a["bev"], b["bev"])


def test_traffic_stopped_short_of_the_barriers_stays_put_instead_of_reversing() -> None:
    from highway_env.vehicle.behavior import IDMVehicle

    env = make_env("rawmpc/construction-zone-v0")
    env.reset(seed=0)
    u = env.unwrapped
    lane_index, start, _ = u.zone
    lane = u.road.network.get_lane(lane_index)
    car = IDMVehicle(u.road, lane.position(start - 6.0, 0.0), lane.heading_at(start), speed=0.0)
    car.enable_lane_change = False
    u.road.vehicles.append(car)
    car.act()
    assert car.action["acceleration"] < -1.0  # IDM brakes at a standstill, too close to them
    frames = []
    u.frame_callbacks.append(
        lambda e: frames.append((car.speed, lane.local_coordinates(car.position)[0]))
    )
    env.step(np.array([0.0, 0.0, 0.0]))
    speeds, positions = np.array(frames).T
    assert len(frames) == 5 and (speeds == 0.0).all()  # highway-env's own would reach -3 m/s
    assert np.all(np.diff(positions) >= 0) and positions[0] >= start - 6.0
    env.close()


def test_no_vehicle_of_a_route_drives_backwards() -> None:
    env = make_env("rawmpc/construction-zone-v0", {"expert_in_info": True})
    _, info = env.reset(seed=1000)  # a queue forms at the barriers, and one car would reverse
    slowest = []
    env.unwrapped.frame_callbacks.append(
        lambda e: slowest.append(min(v.speed for v in e.road.vehicles))
    )
    done = False
    while not done:
        _, _, terminated, truncated, info = env.step(info["expert_action"])
        done = terminated or truncated
    assert min(slowest) == 0.0  # some car stopped (at -0.65 m/s in highway-env's traffic)
    env.close()
