"""Gymnasium ids of the scenario suite, and ``make_env`` from a Hydra ``env`` config."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym

SCENARIOS: dict[str, str] = {
    "rawmpc/highway-v0": "rawmpc_lit.env.scenarios:HighwayScenario",
    "rawmpc/merge-v0": "rawmpc_lit.env.scenarios:MergeScenario",
    "rawmpc/exit-v0": "rawmpc_lit.env.scenarios:ExitScenario",
    "rawmpc/intersection-v0": "rawmpc_lit.env.scenarios:IntersectionScenario",
    "rawmpc/roundabout-v0": "rawmpc_lit.env.scenarios:RoundaboutScenario",
    "rawmpc/racetrack-v0": "rawmpc_lit.env.scenarios:RacetrackScenario",
    "rawmpc/construction-zone-v0": "rawmpc_lit.env.scenarios:ConstructionZoneScenario",
    "rawmpc/emergency-brake-v0": "rawmpc_lit.env.scenarios:EmergencyBrakeScenario",
}


def register_scenarios() -> None:
    for env_id, entry_point in SCENARIOS.items():
        if env_id not in gym.registry:
            gym.register(id=env_id, entry_point=entry_point)


def make_env(env_id: str, config: Mapping[str, Any] | None = None, **kwargs: Any) -> gym.Env:
    """``gym.make`` a scenario by id with a (possibly partial) config."""
    if env_id not in SCENARIOS:
        raise ValueError(f"unknown scenario {env_id!r}; choose one of {sorted(SCENARIOS)}")
    register_scenarios()
    return gym.make(env_id, config=dict(config or {}), **kwargs)


def make_env_from_cfg(cfg: Mapping[str, Any], **overrides: Any) -> gym.Env:
    """Build a scenario from a Hydra ``env`` group node (``id`` plus highway-env ``config``)."""
    config = dict(cfg.get("config") or {})
    config.update(overrides)
    return make_env(cfg["id"], config)
