"""The memoised right-of-way check changes nothing but speed."""

from __future__ import annotations

import numpy as np
from highway_env.road.regulation import RegulatedRoad

from rawmpc_lit.bench.env import ReferenceIntersection
from rawmpc_lit.env.regulation import FastRegulatedRoad
from rawmpc_lit.env.scenarios import IntersectionScenario


def trace(env_cls, seed: int, steps: int) -> list[np.ndarray]:
    env = env_cls(config={"expert_in_info": True})
    _, info = env.reset(seed=seed)
    states = []
    for _ in range(steps):
        _, _, terminated, truncated, info = env.step(info["expert_action"])
        states.append(
            np.array(
                [
                    [
                        *v.position,
                        v.heading,
                        v.speed,
                        getattr(v, "target_speed", 0.0),
                        getattr(v, "is_yielding", False),
                    ]
                    for v in env.road.vehicles
                ]
            )
        )
        if terminated or truncated:
            break
    return states


def test_same_trajectories_as_highway_env() -> None:
    assert isinstance(IntersectionScenario().road, FastRegulatedRoad)
    assert not isinstance(ReferenceIntersection().road, FastRegulatedRoad)
    assert isinstance(ReferenceIntersection().road, RegulatedRoad)
    yielded = False
    for seed in (0, 1, 2):
        fast, reference = (
            trace(IntersectionScenario, seed, 25),
            trace(ReferenceIntersection, seed, 25),
        )
        assert len(fast) == len(reference)
        for a, b in zip(fast, reference, strict=True):
            np.testing.assert_array_equal(a, b)  # yield decisions (the last column) included
        yielded |= any(state[:, -1].any() for state in fast)
    assert yielded  # the equivalence is exercised on real yield decisions
