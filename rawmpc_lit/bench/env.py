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

from rawmpc_lit.env import make_env
from rawmpc_lit.env.collector import ParallelCollector, constant_policy, default_workers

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
}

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


def run(quick: bool = False) -> dict[str, Any]:
    states, repeats = (10, 3) if quick else (60, 5)
    steps, rounds = (40, 1) if quick else (300, 3)
    raster_ms, grid_ms = raster_vs_grid("rawmpc/highway-v0", states, repeats)
    raster_rb, grid_rb = raster_vs_grid("rawmpc/roundabout-v0", states, repeats)

    raw, wrapped = _raw_env("rawmpc/highway-v0"), make_env("rawmpc/highway-v0")
    raw_action = np.zeros(2, dtype=np.float32)  # ContinuousAction: zero acceleration and steering
    raw_rates, wrapped_rates = [], []
    for r in range(rounds):
        raw_rates.append(steps_per_s(raw, raw_action, steps, seed=r))
        wrapped_rates.append(steps_per_s(wrapped, CRUISE, steps, seed=r))
    raw.close()
    wrapped.close()

    workers = default_workers()
    with ParallelCollector("rawmpc/highway-v0", num_workers=workers, seed=0) as collector:
        collector.collect(constant_policy(CRUISE), 5)  # warm up the workers
        vector_steps = max(steps // workers, 5)
        start = time.perf_counter()
        collector.collect(constant_policy(CRUISE), vector_steps)
        vector_rate = vector_steps * workers / (time.perf_counter() - start)
    wrapped_rate = statistics.median(wrapped_rates)
    raw_rate = statistics.median(raw_rates)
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
        "vector_over_wrapped": vector_rate / wrapped_rate,
        "workers": workers,
        "cpu_count": os.cpu_count(),
    }
