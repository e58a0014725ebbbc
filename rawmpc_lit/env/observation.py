"""The observation dict ``{bev, seg, ego}`` of the scenarios (a highway-env ObservationType)."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.observation import ObservationType
from highway_env.vehicle.objects import Landmark

from rawmpc_lit.env.raster import BEV_CHANNELS, SEG_CLASSES, BEVRasterizer, Boxes, RasterSpec

if TYPE_CHECKING:
    from rawmpc_lit.env.driving import DrivingScenario

EGO_FEATURES: tuple[str, ...] = ("speed", "x", "y", "heading", "yaw_rate", "goal_dx", "goal_dy")
"""``ego``: speed [m/s]; x, y [m] and heading [rad] in the route frame (origin at the start pose,
x along the start heading, y to its right); yaw rate [rad/s]; goal offset in the ego frame [m]."""
_FAR = 1e4  # [m] bound of positions in the ego vector (routes are far shorter)
EGO_LOW = np.array([0.0, -_FAR, -_FAR, -np.pi, -8 * np.pi, -_FAR, -_FAR], dtype=np.float32)
EGO_HIGH = np.array([50.0, _FAR, _FAR, np.pi, 8 * np.pi, _FAR, _FAR], dtype=np.float32)


def to_frame(origin: np.ndarray, heading: float, points: np.ndarray) -> np.ndarray:
    """World points in the frame at ``origin`` with x along ``heading``, y to its right."""
    fwd = np.array([np.cos(heading), np.sin(heading)])
    right = np.array([-fwd[1], fwd[0]])
    return (np.asarray(points) - origin) @ np.stack([fwd, right], axis=1)


class DrivingObservation(ObservationType):
    """BEV raster, its semantic class map and the ego measurement vector."""

    def __init__(self, env: DrivingScenario, **raster: Any) -> None:
        super().__init__(env)
        self.spec = RasterSpec(**raster)
        self.rasterizer = BEVRasterizer(self.spec)
        self._bev_low = np.zeros(
            (len(self.spec.channels), self.spec.rows, self.spec.cols), dtype=np.float32
        )
        self._bev_low[len(BEV_CHANNELS) :] = -1.0  # velocity channels

    def space(self) -> spaces.Dict:
        spec = self.spec
        return spaces.Dict(
            {
                "bev": spaces.Box(self._bev_low, np.ones_like(self._bev_low), dtype=np.float32),
                "seg": spaces.Box(0, len(SEG_CLASSES) - 1, (spec.rows, spec.cols), dtype=np.uint8),
                "ego": spaces.Box(EGO_LOW, EGO_HIGH, dtype=np.float32),
            }
        )

    def observe(self) -> dict[str, np.ndarray]:
        env = self.env
        ego = env.vehicle
        weather = env.weather
        others = [v for v in env.road.vehicles if v is not ego]
        obstacles = [o for o in env.road.objects if not isinstance(o, Landmark)]
        frame = self.rasterizer.render(
            env.tiles,
            ego.position,
            float(ego.heading),
            (ego.LENGTH, ego.WIDTH),
            ego.velocity,
            Boxes.of(others),
            Boxes.of(obstacles),
            weather.sensing_range,
        )
        bev = frame.bev
        if weather.degrades_sensor:
            rng = env.sensor_rng
            bev = bev + rng.normal(0.0, weather.raster_noise_std, bev.shape).astype(np.float32)
            bev *= rng.random(bev.shape[1:]) >= weather.raster_dropout
            bev = np.clip(bev, self._bev_low, 1.0).astype(np.float32)
        return {"bev": bev, "seg": frame.seg, "ego": self.ego_vector()}

    def ego_vector(self) -> np.ndarray:
        env = self.env
        ego = env.vehicle
        origin, start_heading = env.start_pose
        x, y = to_frame(origin, start_heading, ego.position)
        goal = to_frame(ego.position, ego.heading, env.route_tracker.goal)
        heading = float(
            np.arctan2(np.sin(ego.heading - start_heading), np.cos(ego.heading - start_heading))
        )
        return np.array(
            [ego.speed, x, y, heading, env.yaw_rate, goal[0], goal[1]], dtype=np.float32
        )
