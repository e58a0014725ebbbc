"""How highway-env's IDM/MOBIL expert fares on each scenario (the warm-up driver's quality).

Per scenario, over ``routes`` seeded routes: route completion, success rate and the share of
routes with each event, with 95% intervals (Student t for the mean completion, Wilson for rates).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rawmpc_lit.env import EVENT_TYPES, SCENARIOS, make_env
from rawmpc_lit.eval.metrics import mean_ci, wilson

UNITS: dict[str, str] = {}


def drive_routes(env_id: str, routes: int, first_seed: int = 1000) -> dict[str, np.ndarray]:
    env = make_env(env_id, {"expert_in_info": True})
    completion, success, events = [], [], []
    for seed in range(first_seed, first_seed + routes):
        _, info = env.reset(seed=seed)
        done = False
        while not done:
            _, _, terminated, truncated, info = env.step(info["expert_action"])
            done = terminated or truncated
        completion.append(100 * info["route_completion"])
        success.append(info["is_success"])
        events.append([info["event_counts"][name] > 0 for name in EVENT_TYPES])
    env.close()
    return {
        "completion": np.array(completion),
        "success": np.array(success),
        "events": np.array(events),
    }


def run(quick: bool = False, routes: int | None = None) -> dict[str, Any]:
    routes = routes or (2 if quick else 20)
    results: dict[str, Any] = {"routes": routes}
    for env_id in sorted(SCENARIOS):
        name = env_id.split("/")[1].removesuffix("-v0")
        outcome = drive_routes(env_id, routes)
        mean, low, high = mean_ci(outcome["completion"], bounds=(0.0, 100.0))
        results[f"{name}.completion"] = f"{mean:.1f} [{low:.1f}, {high:.1f}]"
        results[f"{name}.success"] = rate(int(outcome["success"].sum()), routes)
        for j, event in enumerate(EVENT_TYPES):
            results[f"{name}.{event}"] = rate(int(outcome["events"][:, j].sum()), routes)
    return results


def rate(k: int, n: int) -> str:
    """``k/n [low%, high%]`` with the Wilson 95% interval."""
    low, high = wilson(k, n)
    return f"{k}/{n} [{100 * low:.0f}%, {100 * high:.0f}%]"
