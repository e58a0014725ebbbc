"""Vehicles of the scenario suite: the ego, a lead car that brakes hard, the IDM/MOBIL expert."""

from __future__ import annotations

import copy

from highway_env.road.road import LaneIndex, Road, Route
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.kinematics import Vehicle


class EgoVehicle(Vehicle):
    """The controlled vehicle: the kinematic bicycle; it brakes to a stop, never reverses."""

    MIN_SPEED = 0.0

    def step(self, dt: float) -> None:
        super().step(dt)
        self.speed = max(self.speed, 0.0)


def apply_friction(vehicle: Vehicle, friction: float) -> None:
    """Scale an IDM vehicle's acceleration and braking limits (instance attributes shadow the
    class's)."""
    if getattr(vehicle, "friction", None) == friction or not isinstance(vehicle, IDMVehicle):
        return
    vehicle.ACC_MAX = type(vehicle).ACC_MAX * friction
    vehicle.COMFORT_ACC_MAX = type(vehicle).COMFORT_ACC_MAX * friction
    vehicle.COMFORT_ACC_MIN = type(vehicle).COMFORT_ACC_MIN * friction
    vehicle.friction = friction


class IntersectionVehicle(IDMVehicle):
    """The intersection's traffic. highway-env's intersection task retunes its vehicle class's IDM
    constants in place on every reset; handing it this subclass keeps that change from leaking
    into every other scenario made later in the same process."""


class SuddenBrakingVehicle(IDMVehicle):
    """An IDM car that from ``brake_time`` [s] on brakes at ``brake_deceleration`` to a stop."""

    def __init__(self, *args, brake_time: float = 5.0, brake_deceleration: float = 8.0, **kwargs):
        super().__init__(*args, **kwargs)
        self.brake_time = brake_time
        self.brake_deceleration = brake_deceleration
        self.clock = 0.0
        self.enable_lane_change = False

    @property
    def braking(self) -> bool:
        return self.clock >= self.brake_time

    def act(self, action: dict | str | None = None) -> None:
        super().act(action)
        if self.braking and not self.crashed:
            decel = self.brake_deceleration * getattr(self, "friction", 1.0)
            self.action["acceleration"] = -min(decel, self.speed / 0.1)

    def step(self, dt: float) -> None:
        self.clock += dt
        super().step(dt)
        self.speed = max(self.speed, 0.0)


class ExpertDriver:
    """highway-env's IDM/MOBIL driver in the ego's seat, at the policy's control rate.

    A shadow ``IDMVehicle`` is put at the ego's state before every decision; it sees the road
    without the ego (or it would follow itself). IDM/MOBIL is a feedback law meant to run at the
    simulation rate, while the policy holds one action for a whole policy period: held at 2 Hz
    its lateral controller oscillates off the road. So the shadow drives the coming period alone,
    frame by frame (other road users frozen), and the expert action is the mean of its controls.
    Its lane-change state (target lane, MOBIL timer) persists between decisions, as for any IDM
    car.
    """

    def __init__(
        self, road: Road, ego: Vehicle, route: Route, target_speed: float, friction: float
    ):
        self.shadow = IDMVehicle(
            road,
            ego.position.copy(),
            ego.heading,
            ego.speed,
            target_speed=target_speed,
            route=route,
        )
        self.shadow.target_lane_index = ego.lane_index
        apply_friction(self.shadow, friction)

    def controls(self, road: Road, ego: Vehicle, frames: int, dt: float) -> tuple[float, float]:
        """Mean (acceleration [m/s²], steering [rad]) of IDM/MOBIL over ``frames`` steps of
        ``dt``."""
        if ego.crashed:
            return -self.shadow.COMFORT_ACC_MAX, 0.0
        view = copy.copy(road)
        view.vehicles = [v for v in road.vehicles if v is not ego]
        shadow = self.shadow
        shadow.road = view
        shadow.position = ego.position.copy()
        shadow.heading = ego.heading
        shadow.speed = ego.speed
        shadow.lane_index: LaneIndex = ego.lane_index
        shadow.lane = ego.lane
        shadow.crashed = False
        acceleration = steering = 0.0
        for _ in range(frames):
            shadow.act()
            acceleration += shadow.action["acceleration"]
            steering += shadow.action["steering"]
            shadow.step(dt)
        shadow.road = road
        return acceleration / frames, steering / frames
