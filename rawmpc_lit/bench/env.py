"""Driving-layer benchmark: rasteriser vs highway-env's OccupancyGrid, and step throughput.

All ratios are measured in one process, on the same states / seeds, with the two sides
interleaved round by round (these machines are noisy); each figure is the median over rounds.
"""

from __future__ import annotations

import os
import statistics
import time
from typing import Any

import gymnasium as gym
import numpy as np
from highway_env.envs.common.observation import OccupancyGridObservation
from highway_env.road.regulation import RegulatedRoad

from rawmpc_lit.env import make_env
from rawmpc_lit.env.collector import ParallelCollector, constant_policy, default_workers
from rawmpc_lit.env.scenarios import IntersectionScenario

UNITS = {
    "raster_ms": "ms / frame (median)",
    "occupancy_grid_ms": "ms / frame (median)",
    "raster_speedup": "x (target >= 10)",
    "raster_ms_roundabout": "ms / frame (median)",
    "occupancy_grid_ms_roundabout": "ms / frame (median)",
    "raster_speedup_roundabout": "x (target >= 15)",
    "raw_steps_per_s": "steps / s",
    "wrapped_steps_per_s": "steps / s",
    "wrapped_over_raw": "x (target >= 0.85)",
    "vector_steps_per_s": "steps / s",
    "vector_over_wrapped": "x (target >= 1.6)",
    "workers": "processes",
    "envs_per_worker": "envs stepped in turn by each worker",
    "intersection_steps_per_s": "steps / s (memoised right-of-way check)",
    "intersection_reference_steps_per_s": "steps / s (highway-env's RegulatedRoad)",
    "regulation_speedup": "x",
    "reference_conflict_share": "share of the reference step in enforce_road_rules",
}


class TimedRegulatedRoad(RegulatedRoad):
    """highway-env's own ``RegulatedRoad``, adding up the time its right-of-way passes take."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.seconds = 0.0

    def enforce_road_rules(self) -> None:
        start = time.perf_counter()
        super().enforce_road_rules()
        self.seconds += time.perf_counter() - start


class ReferenceIntersection(IntersectionScenario):
    """The intersection scenario on highway-env's ``RegulatedRoad`` (the speed reference)."""

    conflict_seconds = 0.0
    """Time spent in the right-of-way check over this env's life [s]."""

    def _make_road(self) -> None:
        if isinstance(getattr(self, "road", None), TimedRegulatedRoad):
            self.conflict_seconds += self.road.seconds
        super()._make_road()
        fast = self.road
        self.road = TimedRegulatedRoad(network=fast.network, np_random=fast.np_random)


CRUISE = np.array([0.0, 0.0, 0.0], dtype=np.float32)  # no steering, no throttle, no brake


def _occupancy_grid(env: gym.Env) -> OccupancyGridObservation:
    spec = env.unwrapped.observation_type.spec
    behind = spec.rows * spec.resolution - spec.ahead
    half = spec.cols * spec.resolution / 2
    return OccupancyGridObservation(
        env.unwrapped,
        features=["presence", "on_road"],
        grid_size=[[-behind, spec.ahead], [-half, half]],
        grid_step=[spec.resolution, spec.resolution],
        align_to_vehicle_axes=True,
    )


def _time_ms(fn, repeats: int) -> float:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - start) * 1e3)
    return statistics.median(samples)


def raster_vs_grid(env_id: str, states: int, repeats: int) -> tuple[float, float]:
    """Median ms per frame of our observation and of OccupancyGrid on the same driven states."""
    env = make_env(env_id, {"expert_in_info": True})
    ours, grid = [], []
    try:
        _, info = env.reset(seed=0)
        occupancy = _occupancy_grid(env)
        observe = env.unwrapped.observation_type.observe
        for _ in range(states):
            ours.append(_time_ms(observe, repeats))
            grid.append(_time_ms(occupancy.observe, repeats))
            _, _, terminated, truncated, info = env.step(info["expert_action"])
            if terminated or truncated:
                _, info = env.reset()
    finally:
        env.close()
    return statistics.median(ours), statistics.median(grid)


def _raw_env(env_id: str) -> gym.Env:
    """The highway-env task the scenario derives from, configured alike, with its Kinematics obs."""
    ours = make_env(env_id).unwrapped
    shared = {
        k: ours.config[k]
        for k in (
            "lanes_count",
            "vehicles_count",
            "vehicles_density",
            "simulation_frequency",
            "policy_frequency",
            "ego_spacing",
        )
    }
    shared["duration"] = ours.config["time_limit"]
    ours.close()
    return gym.make(
        type(ours).base_env_id,
        config={
            "observation": {"type": "Kinematics"},
            "action": {"type": "ContinuousAction"},
            **shared,
        },
    )


def steps_per_s(env: gym.Env, action: np.ndarray, steps: int, seed: int) -> float:
    env.reset(seed=seed)
    start = time.perf_counter()
    for _ in range(steps):
        _, _, terminated, truncated, _ = env.step(action.copy())
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - start)


def vector_steps_per_s(collector: ParallelCollector, steps: int) -> float:
    """Environment steps per second of the collector over about ``steps`` environment steps."""
    vector_steps = max(steps // collector.num_envs, 3)
    start = time.perf_counter()
    collector.collect(constant_policy(CRUISE), vector_steps)
    return vector_steps * collector.num_envs / (time.perf_counter() - start)


def regulation(steps: int, rounds: int) -> dict[str, float]:
    """Intersection steps/s with the memoised right-of-way check and with highway-env's own."""
    fast_rates, ref_rates, shares = [], [], []
    for r in range(rounds):
        fast_rates.append(steps_per_s(IntersectionScenario(), CRUISE, steps, seed=r))
        reference = ReferenceIntersection()
        start = time.perf_counter()
        ref_rates.append(steps_per_s(reference, CRUISE, steps, seed=r))
        total = time.perf_counter() - start
        shares.append((reference.conflict_seconds + reference.road.seconds) / total)
    fast, ref = statistics.median(fast_rates), statistics.median(ref_rates)
    return {
        "intersection_steps_per_s": fast,
        "intersection_reference_steps_per_s": ref,
        "regulation_speedup": statistics.median(
            f / r for f, r in zip(fast_rates, ref_rates, strict=True)
        ),
        "reference_conflict_share": statistics.median(shares),
    }


def run(quick: bool = False) -> dict[str, Any]:
    states, repeats = (10, 3) if quick else (60, 5)
    steps, rounds = (40, 1) if quick else (150, 9)
    raster_ms, grid_ms = raster_vs_grid("rawmpc/highway-v0", states, repeats)
    raster_rb, grid_rb = raster_vs_grid("rawmpc/roundabout-v0", states, repeats)

    raw, wrapped = _raw_env("rawmpc/highway-v0"), make_env("rawmpc/highway-v0")
    raw_action = np.zeros(2, dtype=np.float32)  # ContinuousAction: zero acceleration and steering
    collector = ParallelCollector("rawmpc/highway-v0", num_workers=default_workers(), seed=0)
    collector.collect(constant_policy(CRUISE), 3)  # warm up the workers
    raw_rates, wrapped_rates, vector_rates = [], [], []
    for r in range(rounds):  # interleaved, so that machine noise hits all three alike
        raw_rates.append(steps_per_s(raw, raw_action, steps, seed=r))
        wrapped_rates.append(steps_per_s(wrapped, CRUISE, steps, seed=r))
        vector_rates.append(vector_steps_per_s(collector, steps))
    raw.close()
    wrapped.close()
    collector.close()
    wrapped_rate = statistics.median(wrapped_rates)
    raw_rate = statistics.median(raw_rates)
    vector_rate = statistics.median(vector_rates)
    return {
        "raster_ms": raster_ms,
        "occupancy_grid_ms": grid_ms,
        "raster_speedup": grid_ms / raster_ms,
        "raster_ms_roundabout": raster_rb,
        "occupancy_grid_ms_roundabout": grid_rb,
        "raster_speedup_roundabout": grid_rb / raster_rb,
        "raw_steps_per_s": raw_rate,
        "wrapped_steps_per_s": wrapped_rate,
        "wrapped_over_raw": statistics.median(
            w / r for w, r in zip(wrapped_rates, raw_rates, strict=True)
        ),
        "vector_steps_per_s": vector_rate,
        "vector_over_wrapped": statistics.median(
            v / w for v, w in zip(vector_rates, wrapped_rates, strict=True)
        ),
        "workers": collector.num_workers,
        "envs_per_worker": collector.envs_per_worker,
        "cpu_count": os.cpu_count(),
        **regulation(steps // 3, rounds),
    }
