"""The paper's action ``A = (steer in [-1, 1], throttle in [0, 1], brake in [0, 1])``.

Mapped onto highway-env's kinematic bicycle (what its ``ContinuousAction`` drives):
``acceleration = throttle * a_max - brake * b_max`` and ``steering = steer * delta_max``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from highway_env.envs.common.action import ActionType

from rawmpc_lit.env.vehicles import EgoVehicle

ACTION_LOW = np.array([-1.0, 0.0, 0.0], dtype=np.float32)
ACTION_HIGH = np.array([1.0, 1.0, 1.0], dtype=np.float32)
ACTION_NAMES = ("steer", "throttle", "brake")


def acceleration_of(limits: Any, throttle: Any, brake: Any) -> Any:
    """``a = friction (throttle a_max - brake b_max)`` [m/s²] under ``limits``' actuator limits
    (its ``max_acceleration``, ``max_braking`` and ``friction``: a ``DrivingAction``'s, or the
    planner's ``EgoKinematics``), for floats, arrays and tensors alike."""
    return limits.friction * (throttle * limits.max_acceleration - brake * limits.max_braking)


def validate_action(action: Any) -> np.ndarray:
    """Clip a (steer, throttle, brake) triple into range; raise on NaN/inf or a wrong shape."""
    arr = np.asarray(action, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"action must have shape (3,) = (steer, throttle, brake), got {arr.shape}")
    bad = ~np.isfinite(arr)
    if bad.any():
        named = ", ".join(f"{ACTION_NAMES[i]}={arr[i]}" for i in np.flatnonzero(bad))
        raise ValueError(f"action has non-finite values: {named}")
    return np.clip(arr, ACTION_LOW, ACTION_HIGH)


class DrivingAction(ActionType):
    """highway-env action type for the (steer, throttle, brake) triple."""

    def __init__(
        self,
        env,
        max_acceleration: float = 3.0,
        max_braking: float = 8.0,
        max_steering: float = np.pi / 4,
        friction: float = 1.0,
        **kwargs: Any,
    ) -> None:
        super().__init__(env)
        if max_acceleration <= 0 or max_braking <= 0 or max_steering <= 0:
            raise ValueError("max_acceleration, max_braking and max_steering must be positive")
        self.max_acceleration = max_acceleration
        self.max_braking = max_braking
        self.max_steering = max_steering
        self.friction = friction
        self.last_action = np.zeros(3)

    def space(self) -> spaces.Box:
        return spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)

    @property
    def vehicle_class(self) -> type[EgoVehicle]:
        return EgoVehicle

    def to_controls(self, action: np.ndarray) -> dict[str, float]:
        steer, throttle, brake = validate_action(action)
        acceleration = acceleration_of(self, throttle, brake)
        return {"acceleration": float(acceleration), "steering": float(steer * self.max_steering)}

    def from_controls(self, acceleration: float, steering: float) -> np.ndarray:
        """The triple that produces ``acceleration`` [m/s²] and ``steering`` [rad] (clipped)."""
        limit_up = self.friction * self.max_acceleration
        limit_down = self.friction * self.max_braking
        return np.array(
            [
                np.clip(steering / self.max_steering, -1, 1),
                np.clip(max(acceleration, 0.0) / limit_up, 0, 1),
                np.clip(max(-acceleration, 0.0) / limit_down, 0, 1),
            ],
            dtype=np.float32,
        )

    def act(self, action: np.ndarray) -> None:
        self.controlled_vehicle.act(self.to_controls(action))
        self.last_action = validate_action(action)
