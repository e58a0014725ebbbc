"""A drop-in ``RegulatedRoad`` whose right-of-way check does the same work once, not N-1 times.

highway-env's ``RegulatedRoad.enforce_road_rules`` tests every pair of vehicles with
``is_conflict_possible``, which predicts *both* vehicles' constant-speed trajectories by
deep-copying each vehicle (and with it the whole road). A vehicle's prediction depends only on
the state at the start of the pass and on its ``target_speed`` (which the pass itself sets to 0
for a vehicle that must yield), so it is the same for each of its N-1 pairs: this subclass
computes it once per (vehicle, target speed) per pass and reuses it. The pairwise test itself is
unchanged, so every yield decision is identical (``tests/test_env_regulation.py`` checks the
trajectories step by step against the original).
"""

from __future__ import annotations

import numpy as np
from highway_env import utils
from highway_env.road.regulation import RegulatedRoad
from highway_env.vehicle.kinematics import Vehicle

HORIZON = 3
STEP = 0.25


class FastRegulatedRoad(RegulatedRoad):
    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._predictions: dict[tuple[int, float], tuple[list[np.ndarray], list[float]]] = {}

    def enforce_road_rules(self) -> None:
        self._predictions = {}
        try:
            super().enforce_road_rules()
        finally:
            self._predictions = {}

    def _predict(self, vehicle: Vehicle, horizon: float, step: float):
        key = (id(vehicle), getattr(vehicle, "target_speed", None))
        if key not in self._predictions:
            times = np.arange(step, horizon, step)
            self._predictions[key] = vehicle.predict_trajectory_constant_speed(times)
        return self._predictions[key]

    def is_conflict_possible(
        self, v1: Vehicle, v2: Vehicle, horizon: int = HORIZON, step: float = STEP
    ) -> bool:
        positions_1, headings_1 = self._predict(v1, horizon, step)
        positions_2, headings_2 = self._predict(v2, horizon, step)
        for position_1, heading_1, position_2, heading_2 in zip(
            positions_1, headings_1, positions_2, headings_2, strict=False
        ):
            if np.linalg.norm(position_2 - position_1) > v1.LENGTH:
                continue
            if utils.rotated_rectangles_intersect(
                (position_1, 1.5 * v1.LENGTH, 0.9 * v1.WIDTH, heading_1),
                (position_2, 1.5 * v2.LENGTH, 0.9 * v2.WIDTH, heading_2),
            ):
                return True
        return False
