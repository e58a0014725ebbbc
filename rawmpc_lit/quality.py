"""``python -m rawmpc_lit.quality --run DIR --env ID``: how good a trained run is.

1. Event prediction on held-out rollouts that contain collisions (route seeds 10000+, never used
   in training), driven by random smooth candidates and, half of the segments, full throttle
   into the traffic; only episodes with a collision are kept. The world model rolls each window
   out with the executed actions; recall and precision per event type at probability 0.5.
2. Closed loop on held-out routes: the collision rate (share of routes with any collision, Wilson
   95% interval) and mean route completion of RaWMPC, of the same predictive control over random
   candidates, and of the proposer alone (no action selection).
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from rawmpc_lit.agents.loading import random_candidate_agent, rawmpc_agent
from rawmpc_lit.agents.rawmpc import PlanningAgent
from rawmpc_lit.env import make_env
from rawmpc_lit.eval.events import event_episode, scores
from rawmpc_lit.eval.metrics import mean_ci, wilson
from rawmpc_lit.lit.world_model_module import WorldModelModule

HELD_OUT = 10_000


def event_quality(run_dir: Path, env_id: str, episodes: int, horizon: int) -> dict[str, Any]:
    """Pooled event-prediction scores over ``episodes`` held-out episodes with a collision."""
    model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model.eval()
    env = make_env(env_id)
    counts: Counter[str] = Counter()
    kept = 0
    for i in range(5 * episodes):
        if kept == episodes:
            break
        found = event_episode(model, env, HELD_OUT + i, horizon)
        kept += int(found.pop("kept"))
        counts.update(found)
    return {"episodes": kept, **scores(counts)}


def closed_loop(agent: PlanningAgent, env_id: str, routes: int) -> dict[str, Any]:
    env = make_env(env_id)
    collided, completion = [], []
    for i in range(routes):
        obs, info = env.reset(seed=HELD_OUT + i)
        agent.reset()
        done = False
        while not done:
            obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
            done = terminated or truncated
        counts = info["event_counts"]
        collided.append(counts["collision_vehicle"] + counts["collision_static"] > 0)
        completion.append(100 * info["route_completion"])
    k = int(np.sum(collided))
    low, high = wilson(k, routes)
    mean, c_low, c_high = mean_ci(np.array(completion), bounds=(0.0, 100.0))
    return {
        "collision_rate": k / routes,
        "collision_ci": [low, high],
        "completion": mean,
        "completion_ci": [c_low, c_high],
        "routes": routes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.quality", description=__doc__)
    parser.add_argument("--run", type=Path, required=True, help="a finished training run directory")
    parser.add_argument("--env", required=True, help="scenario id, e.g. rawmpc/highway-v0")
    parser.add_argument("--routes", type=int, default=20)
    parser.add_argument("--event-episodes", type=int, default=20)
    parser.add_argument("--out", type=Path, help="write the JSON here too")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    horizon = rawmpc_agent(args.run).controller.horizon
    results: dict[str, Any] = {
        "run": str(args.run),
        "env": args.env,
        "events": event_quality(args.run, args.env, args.event_episodes, horizon),
        "rawmpc": closed_loop(rawmpc_agent(args.run), args.env, args.routes),
        "random_candidates": closed_loop(random_candidate_agent(args.run), args.env, args.routes),
        "proposer_alone": closed_loop(
            rawmpc_agent(args.run, action_selection=False), args.env, args.routes
        ),
    }
    results["seconds"] = time.perf_counter() - start
    text = json.dumps(results, indent=2)
    print(text)
    if args.out:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
