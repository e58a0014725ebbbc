"""Per-step traffic events ``E`` (the paper's alpha event types, DESIGN §2).

- ``collision_vehicle``: the ego came into contact with a moving vehicle during the step;
- ``collision_static``: ... with an obstacle, or with a vehicle standing still (``static_speed``);
- ``off_road``: the ego's centre is off the drivable surface (no lane, widened by ``offroad_margin``
  to bridge the slivers between joining lanes, contains it);
- ``rule_violation``: faster than the lane's limit plus ``speed_tolerance``, or driving against
  the direction of every lane the ego is on (wrong way).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import AbstractLane
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle
from highway_env.vehicle.objects import Landmark, Obstacle, RoadObject

from rawmpc_lit.env import geometry

EVENT_TYPES: tuple[str, ...] = (
    "collision_vehicle",
    "collision_static",
    "off_road",
    "rule_violation",
)


@dataclass(frozen=True)
class StepEvents:
    collision_vehicle: bool = False
    collision_static: bool = False
    off_road: bool = False
    rule_violation: bool = False
    speeding: bool = False
    wrong_way: bool = False

    def as_dict(self) -> dict[str, bool]:
        return {name: getattr(self, name) for name in EVENT_TYPES}

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, name) for name in EVENT_TYPES], dtype=np.float32)

    @property
    def collision(self) -> bool:
        return self.collision_vehicle or self.collision_static


class EventMonitor:
    """Detects the ego's events step by step from the simulator state."""

    def __init__(
        self,
        lanes: Sequence[AbstractLane],
        speed_tolerance: float = 1.0,
        offroad_margin: float = 0.5,
        static_speed: float = 0.5,
    ) -> None:
        self.lanes = list(lanes)
        self.speed_tolerance = speed_tolerance
        self.offroad_margin = offroad_margin
        self.static_speed = static_speed
        self._crashed: dict[int, bool] = {}

    def snapshot(self, road: Road) -> None:
        """Remember who had crashed before the step (call right before simulating)."""
        self._crashed = {id(o): bool(o.crashed) for o in self._collidables(road)}

    @staticmethod
    def _collidables(road: Road) -> list[RoadObject]:
        return [o for o in [*road.vehicles, *road.objects] if not isinstance(o, Landmark)]

    def collision_partner(self, road: Road, ego: Vehicle) -> RoadObject | None:
        """What ``ego`` collided with: the nearest object that crashed since the last
        ``snapshot`` (the nearest of all, if none did); ``None`` on an empty road."""
        others = [o for o in self._collidables(road) if o is not ego]
        if not others:
            return None
        fresh = [o for o in others if o.crashed and not self._crashed.get(id(o), False)]
        pool = fresh or others
        return min(pool, key=lambda o: float(np.linalg.norm(o.position - ego.position)))

    def is_static(self, other: RoadObject) -> bool:
        """Whether a collision with ``other`` is ``collision_static``: an obstacle, or a vehicle
        standing still (below ``static_speed``)."""
        return isinstance(other, Obstacle) or abs(other.speed) < self.static_speed

    def observe(self, road: Road, ego: Vehicle, was_crashed: bool) -> StepEvents:
        """Events of the step that just ran; ``was_crashed`` is the ego's flag before it."""
        collision_vehicle = collision_static = False
        if ego.crashed and not was_crashed:
            partner = self.collision_partner(road, ego)
            static = partner is not None and self.is_static(partner)
            collision_static, collision_vehicle = static, not static
        hit = geometry.lanes_at(self.lanes, ego.position, ego.heading, self.offroad_margin)
        limits = [lane.speed_limit for lane in hit.lanes if lane.speed_limit is not None]
        speeding = bool(limits) and ego.speed > max(limits) + self.speed_tolerance
        return StepEvents(
            collision_vehicle=collision_vehicle,
            collision_static=collision_static,
            off_road=not hit.on_road,
            rule_violation=speeding or hit.wrong_way,
            speeding=speeding,
            wrong_way=hit.wrong_way,
        )
