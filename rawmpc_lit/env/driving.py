"""``DrivingScenario``: what every scenario of the suite adds on top of its highway-env task.

Mixed in before a highway-env environment class, it replaces the task's action and observation
with the paper's (``DrivingAction``, ``DrivingObservation``), gives each episode a route and a goal
``p*``, detects the per-step events, applies the weather (one preset, or a list of them of which
each episode draws one: training on a mix for the domain-shift study), and ends episodes by the
suite's rules:

- terminated: a collision (``terminate_on_collision``), the route completed, off the road for more
  than ``offroad_patience`` seconds, or slower than ``stuck_speed`` for ``stuck_patience`` seconds;
- truncated: ``time_limit`` seconds elapsed.

The reward is the negative per-step cost of Eq. 6 without discounting: metres of route progress
minus ``sum_j lambda_j * E_j`` over the step's events.

With ``record_frames`` the info also carries the ego's state at every simulation frame of the
step (``frames``: x, y, heading, speed, and the mean speed of the vehicles within
``surround_radius``, NaN if none), which the benchmark's comfort and efficiency metrics need.
``frame_callbacks`` (functions of the env) run after every simulation frame.

Traffic never drives backwards: highway-env lets a vehicle's speed fall to
``Vehicle.MIN_SPEED`` (-40 m/s), and IDM brakes at up to its ``ACC_MAX`` (6 m/s²) wherever the gap
ahead is short of the one it wants, also at a standstill, so a car queued at the construction
zone's barriers reverses at several m/s into whoever is behind or beside it. Every vehicle's speed
is held at 0 or more after each simulation frame (``hold_traffic_forward``).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Mapping
from dataclasses import asdict
from typing import Any

import numpy as np
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.road import Road

from rawmpc_lit.env.action import DrivingAction, validate_action
from rawmpc_lit.env.events import EVENT_TYPES, EventMonitor, StepEvents
from rawmpc_lit.env.observation import DrivingObservation, to_frame
from rawmpc_lit.env.raster import DEFAULT_SENSOR, network_lanes, tiles_for
from rawmpc_lit.env.route import Route, RouteTracker
from rawmpc_lit.env.vehicles import ExpertDriver, apply_friction
from rawmpc_lit.env.weather import resolve_weather

DEFAULT_EVENT_WEIGHTS = {
    "collision_vehicle": 30.0,
    "collision_static": 30.0,
    "off_road": 10.0,
    "rule_violation": 15.0,
}


def deep_update(base: dict[str, Any], delta: Mapping[str, Any]) -> dict[str, Any]:
    """Recursively merge ``delta`` into ``base`` (in place) and return it."""
    for key, value in delta.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            deep_update(base[key], value)
        else:
            base[key] = value
    return base


def hold_traffic_forward(road: Road) -> None:
    """Stop, rather than reverse, every vehicle that braked past a standstill (module
    docstring): the next frame moves it by its speed, so it does not move backwards."""
    for vehicle in road.vehicles:
        if vehicle.speed < 0.0:
            vehicle.speed = 0.0


class DrivingScenario(AbstractEnv):
    """Mixin for a highway-env task; subclasses say where the route goes (``_make_route``)."""

    base_env_id: str = ""
    """The highway-env task this scenario derives from (the benchmark's raw reference)."""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config["observation"] = asdict(DEFAULT_SENSOR)
        config["action"] = {
            "max_acceleration": 3.0,
            "max_braking": 8.0,
            "max_steering": float(np.pi / 4),
        }
        config.update(
            {
                "simulation_frequency": 10,
                "policy_frequency": 2,
                "time_limit": 40.0,
                "weather": "sunny",
                "event_weights": dict(DEFAULT_EVENT_WEIGHTS),
                "speed_tolerance": 1.0,
                "offroad_margin": 0.5,
                "terminate_on_collision": True,
                "offroad_patience": 2.0,
                "stuck_patience": 15.0,
                "stuck_speed": 0.5,
                "expert_in_info": False,
                "record_frames": False,
                "surround_radius": 50.0,
                "expert_target_speed": None,
                "offscreen_rendering": True,
            }
        )
        return config

    def configure(self, config: Mapping[str, Any] | None) -> None:
        if config:
            unknown = set(config) - set(self.config)
            if unknown:
                raise ValueError(f"{type(self).__name__}: unknown config keys {sorted(unknown)}")
            deep_update(self.config, config)
        super().configure(None)
        spec = self.config["weather"]
        mix = spec if isinstance(spec, list | tuple) else [spec]
        if not mix:
            raise ValueError("weather: give a preset, a mapping, or a non-empty list of them")
        self.weathers = [resolve_weather(w) for w in mix]
        self.weather = self.weathers[0]
        missing = set(EVENT_TYPES) - set(self.config["event_weights"])
        if missing:
            raise ValueError(f"event_weights lacks {sorted(missing)}")

    def define_spaces(self) -> None:
        self.observation_type = DrivingObservation(self, **self.config["observation"])
        self.action_type = DrivingAction(
            self, friction=self.weather.friction, **self.config["action"]
        )
        self.observation_space = self.observation_type.space()
        self.action_space = self.action_type.space()

    # -- episode set-up ---------------------------------------------------------------------
    def _make_route(self) -> Route:
        raise NotImplementedError(f"{type(self).__name__} must define its route")

    def _reset(self) -> None:
        if len(self.weathers) > 1:  # a mix: each episode draws its weather
            self.weather = self.weathers[int(self.np_random.integers(len(self.weathers)))]
        super()._reset()
        ego = self.vehicle
        self.tiles = tiles_for(self.road.network, self.observation_type.spec)
        self.route_tracker = RouteTracker(self.road.network, self._make_route())
        self.route_tracker.update(ego.position)
        self.start_pose = (ego.position.copy(), float(ego.heading))
        self.sensor_rng = np.random.default_rng(int(self.np_random.integers(2**63)))
        self.event_monitor = EventMonitor(
            network_lanes(self.road.network),
            self.config["speed_tolerance"],
            self.config["offroad_margin"],
        )
        self.yaw_rate = 0.0
        self.progress_delta = 0.0
        self.events = StepEvents()
        self.event_counts = dict.fromkeys(EVENT_TYPES, 0)
        self.offroad_time = self.stuck_time = 0.0
        self.termination: str | None = None
        self._apply_weather()
        self.frame_callbacks: list[Callable[[DrivingScenario], None]] = []
        self.frame_log = [self.frame_state()] if self.config["record_frames"] else []
        target = self.config["expert_target_speed"] or ego.lane.speed_limit or 25.0
        route = self.route_tracker.route.lane_indices()
        self.expert = ExpertDriver(self.road, ego, route, target, self.weather.friction)

    def _apply_weather(self) -> None:
        for vehicle in self.road.vehicles:
            if vehicle is not self.vehicle:
                apply_friction(vehicle, self.weather.friction)

    # -- stepping ---------------------------------------------------------------------------
    def step(self, action: Any):
        return super().step(validate_action(action))

    def _simulate(self, action: np.ndarray | None = None) -> None:
        ego = self.vehicle
        self._apply_weather()
        self.event_monitor.snapshot(self.road)
        was_crashed, heading = ego.crashed, ego.heading
        progress = self.route_tracker.progress
        self.frame_log = []
        road_step = self.road.step

        def step_frame(dt: float) -> None:
            road_step(dt)
            hold_traffic_forward(self.road)
            if self.config["record_frames"]:
                self.frame_log.append(self.frame_state())
            for callback in self.frame_callbacks:
                callback(self)

        self.road.step = step_frame
        try:
            super()._simulate(action)
        finally:
            del self.road.step
        dt = 1.0 / self.config["policy_frequency"]
        self.yaw_rate = float(
            np.arctan2(np.sin(ego.heading - heading), np.cos(ego.heading - heading)) / dt
        )
        self.events = self.event_monitor.observe(self.road, ego, was_crashed)
        for name, fired in self.events.as_dict().items():
            self.event_counts[name] += int(fired)
        self.route_tracker.update(ego.position)
        self.progress_delta = self.route_tracker.progress - progress
        self.offroad_time = self.offroad_time + dt if self.events.off_road else 0.0
        self.stuck_time = self.stuck_time + dt if ego.speed < self.config["stuck_speed"] else 0.0
        self.termination = self._termination_reason()

    def frame_state(self) -> list[float]:
        """Ego x, y, heading, speed and the surrounding vehicles' mean speed (NaN if none)."""
        ego = self.vehicle
        others = [v for v in self.road.vehicles if v is not ego]
        around = np.nan
        if others:
            positions = np.array([v.position for v in others])
            distance = np.linalg.norm(positions - ego.position, axis=1)
            near = distance <= self.config["surround_radius"]
            if near.any():
                around = float(np.mean([v.speed for v, n in zip(others, near, strict=True) if n]))
        return [*map(float, ego.position), float(ego.heading), float(ego.speed), around]

    def _termination_reason(self) -> str | None:
        if self.config["terminate_on_collision"] and self.vehicle.crashed:
            return "collision"
        if self.route_tracker.complete:
            return "route_completed"
        if self.offroad_time > self.config["offroad_patience"]:
            return "off_road"
        if self.stuck_time > self.config["stuck_patience"]:
            return "stuck"
        return None

    def _rewards(self, action: Any) -> dict[str, float]:
        """Reward terms. They replace the task's own, which fail on continuous actions (merge and
        roundabout test ``action in [0, 2]``)."""
        weights = self.config["event_weights"]
        terms = {"progress": float(self.progress_delta)}
        for name, fired in self.events.as_dict().items():
            terms[name] = -weights[name] * float(fired)
        return terms

    def _reward(self, action: Any) -> float:
        return float(sum(self._rewards(action).values()))

    def _is_terminated(self) -> bool:
        return self.termination is not None

    def _is_truncated(self) -> bool:
        return self.termination is None and self.time >= self.config["time_limit"]

    def _info(self, obs: Any, action: Any | None = None) -> dict:
        """Per-step info. Kept lean: vector envs carry it through a pipe every step. The goal in
        the route frame is constant over an episode, so only ``reset`` reports it."""
        tracker = self.route_tracker
        info = {
            "speed": float(self.vehicle.speed),
            "crashed": bool(self.vehicle.crashed),
            "events": self.events.as_dict(),
            "event_counts": dict(self.event_counts),
            "route_progress": float(tracker.progress),
            "route_length": float(tracker.length),
            "route_completion": float(tracker.completion),
            "is_success": bool(tracker.complete and not any(self.event_counts.values())),
            "termination": self.termination,
            "time": float(self.time),
        }
        if self.config["expert_in_info"]:
            info["expert_action"] = self.expert_action()
        if self.config["record_frames"]:
            info["frames"] = np.array(self.frame_log, dtype=np.float32).reshape(-1, 5)
        return info

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = super().reset(seed=seed, options=options)
        info["goal"] = to_frame(*self.start_pose, self.route_tracker.goal).astype(np.float32)
        return obs, info

    def fork(self) -> DrivingScenario:
        """A deep copy of the scenario, random state included, so that stepping it with the
        same actions repeats what this one will do; the immutable road geometry and raster
        tiles are shared."""
        shared = {id(self.road.network): self.road.network, id(self.tiles): self.tiles}
        return copy.deepcopy(self, memo=shared)

    def expert_action(self) -> np.ndarray:
        """The (steer, throttle, brake) highway-env's IDM/MOBIL driver would apply now."""
        frames = int(self.config["simulation_frequency"] // self.config["policy_frequency"])
        acceleration, steering = self.expert.controls(
            self.road, self.vehicle, frames, 1.0 / self.config["simulation_frequency"]
        )
        return self.action_type.from_controls(acceleration, steering)
