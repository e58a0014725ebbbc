"""Each event fires in a forced situation, and none fires in a clean drive."""

from __future__ import annotations

import numpy as np
from highway_env.vehicle.behavior import IDMVehicle

from rawmpc_lit.env import make_env

THROTTLE = np.array([0.0, 1.0, 0.0])
CRUISE = np.zeros(3)


def drive(env, action, steps: int) -> list[dict]:
    history = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(action)
        history.append(info)
        if terminated or truncated:
            break
    return history


def fired(history: list[dict], name: str) -> bool:
    return any(info["events"][name] for info in history)


def test_drive_into_a_lead_car_is_a_vehicle_collision() -> None:
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 0})
    env.reset(seed=0)
    u = env.unwrapped
    ego = u.vehicle
    lane = ego.lane
    lon, _ = lane.local_coordinates(ego.position)
    lead = IDMVehicle(u.road, lane.position(lon + 15.0, 0.0), lane.heading_at(lon), speed=10.0)
    lead.target_speed = 10.0
    u.road.vehicles.append(lead)
    history = drive(env, THROTTLE, 10)
    assert fired(history, "collision_vehicle")
    assert not fired(history, "collision_static")
    assert history[-1]["termination"] == "collision"
    assert env.unwrapped._rewards(None)["collision_vehicle"] == -30.0


def test_drive_into_barriers_is_a_static_collision() -> None:
    env = make_env(
        "rawmpc/construction-zone-v0", {"vehicles_count": 0, "block_ego_lane_probability": 1.0}
    )
    env.reset(seed=0)
    history = drive(env, CRUISE, 30)
    assert fired(history, "collision_static")
    assert not fired(history, "collision_vehicle")


def test_steering_off_the_road_is_off_road() -> None:
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 0})
    env.reset(seed=0)
    history = drive(env, np.array([0.3, 0.0, 0.0]), 12)
    assert fired(history, "off_road")
    assert not fired(history, "rule_violation")


def test_exceeding_the_limit_is_a_rule_violation() -> None:
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 0})
    env.reset(seed=0)
    u = env.unwrapped
    history = drive(env, THROTTLE, 6)  # 25 m/s + 3 m/s² over 3 s > 30 + 1 m/s
    speeds = [info["speed"] for info in history]
    first = next(i for i, info in enumerate(history) if info["events"]["rule_violation"])
    assert speeds[first] > u.vehicle.lane.speed_limit + u.config["speed_tolerance"]
    assert all(s <= 31.0 for s in speeds[:first])


def test_driving_against_the_traffic_is_a_rule_violation() -> None:
    env = make_env("rawmpc/roundabout-v0")
    env.reset(seed=0)
    u = env.unwrapped
    u.vehicle.heading += np.pi  # turn the ego around on its (one-way) entry lane
    history = drive(env, CRUISE, 1)
    assert history[0]["events"]["rule_violation"]


def test_a_clean_drive_has_no_events() -> None:
    env = make_env("rawmpc/highway-v0", {"expert_in_info": True})
    _, info = env.reset(seed=0)
    history = []
    for _ in range(40):
        _, _, terminated, truncated, info = env.step(info["expert_action"])
        history.append(info)
        if terminated or truncated:
            break
    assert not any(any(info["events"].values()) for info in history)
    assert history[-1]["route_progress"] > 200.0
