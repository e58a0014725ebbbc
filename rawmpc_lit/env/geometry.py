"""Vectorised lane geometry: highway-env lanes evaluated on whole arrays of points.

highway-env answers "where is this point relative to that lane?" one point at a time. The
rasteriser, the event monitor and the route tracker need it for thousands of points at once, so
this module re-derives the closed forms of ``StraightLane``, ``SineLane`` and ``CircularLane``
with numpy broadcasting. The formulas are the same as highway-env's (``local_coordinates``), so a
point is on a lane here exactly when it is on it there, up to the lane-extent convention below.

Convention: a point belongs to a lane's drivable surface when ``0 <= lon <= length`` and
``|lat| <= width / 2``. (highway-env's ``on_lane`` adds a 5 m grace beyond both lane ends to help
its closest-lane search; a drivable-area map must not.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from highway_env.road.lane import AbstractLane, CircularLane, LineType, SineLane, StraightLane

STRIPE_SPACING = 4.33
"""Period of a striped marking along the lane [m] (as highway-env draws it)."""
STRIPE_LENGTH = 3.0
"""Length of one painted stripe [m]."""

PAINTED_LINES = (LineType.STRIPED, LineType.CONTINUOUS, LineType.CONTINUOUS_LINE)


def wrap_to_pi(angle: np.ndarray) -> np.ndarray:
    """Wrap angles to [-pi, pi), element-wise (highway-env's ``utils.wrap_to_pi``)."""
    return ((angle + np.pi) % (2 * np.pi)) - np.pi


def local_coordinates(lane: AbstractLane, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Longitudinal and lateral lane coordinates of ``points`` (shape ``(..., 2)``)."""
    if isinstance(lane, StraightLane):  # SineLane is a StraightLane with a lateral offset
        delta = points - lane.start
        lon = delta @ lane.direction
        lat = delta @ lane.direction_lateral
        if isinstance(lane, SineLane):
            lat = lat - lane.amplitude * np.sin(lane.pulsation * lon + lane.phase)
        return lon, lat
    if isinstance(lane, CircularLane):
        delta = points - lane.center
        phi = np.arctan2(delta[..., 1], delta[..., 0])
        phi = lane.start_phase + wrap_to_pi(phi - lane.start_phase)
        radius = np.hypot(delta[..., 0], delta[..., 1])
        lon = lane.direction * (phi - lane.start_phase) * lane.radius
        lat = lane.direction * (lane.radius - radius)
        return lon, lat
    raise TypeError(
        f"{type(lane).__name__} is not supported by the vectorised lane geometry; "
        "supported lanes: StraightLane, SineLane, CircularLane"
    )


def on_lane(
    lane: AbstractLane, lon: np.ndarray, lat: np.ndarray, margin: float = 0.0
) -> np.ndarray:
    """Whether lane coordinates lie on the lane's drivable surface (see module convention),
    widened laterally by ``margin``."""
    return (np.abs(lat) <= lane.width / 2 + margin) & (lon >= 0) & (lon <= lane.length)


def marking_mask(
    lane: AbstractLane, lon: np.ndarray, lat: np.ndarray, half_width: float
) -> np.ndarray:
    """Cells painted by the lane's side lines, honouring their ``LineType``.

    Side 0 is at lateral ``-width/2`` and side 1 at ``+width/2``, as in highway-env's
    ``LaneGraphics``; striped lines are painted ``STRIPE_LENGTH`` out of every ``STRIPE_SPACING``.
    """
    along = (lon >= 0) & (lon <= lane.length)
    painted = np.zeros(np.shape(lon), dtype=bool)
    for side, line_type in enumerate(lane.line_types or ()):
        if line_type not in PAINTED_LINES:
            continue
        near = np.abs(lat - (side - 0.5) * lane.width) <= half_width
        if line_type == LineType.STRIPED:
            near &= np.mod(lon, STRIPE_SPACING) < STRIPE_LENGTH
        painted |= near & along
    return painted


def lane_bounds(lane: AbstractLane, margin: float) -> tuple[float, float, float, float]:
    """Axis-aligned bounding box ``(xmin, ymin, xmax, ymax)`` of a lane widened by ``margin``."""
    samples = max(int(np.ceil(lane.length / 1.0)), 1) + 1
    s = np.linspace(0.0, lane.length, samples)
    half = lane.width / 2 + margin
    pts = np.array([lane.position(si, side * half) for si in s for side in (-1.0, 1.0)])
    # A lane bulges between samples by at most 1 m of arc: pad by that much.
    pad = margin + 1.0
    return (
        float(pts[:, 0].min() - pad),
        float(pts[:, 1].min() - pad),
        float(pts[:, 0].max() + pad),
        float(pts[:, 1].max() + pad),
    )


@dataclass(frozen=True)
class LaneHit:
    """Where a point lies on the lanes that contain it."""

    lanes: tuple[AbstractLane, ...]
    local_angles: tuple[float, ...]

    @property
    def on_road(self) -> bool:
        return bool(self.lanes)

    @property
    def wrong_way(self) -> bool:
        """On the road, and against the direction of travel of every lane it is on."""
        return self.on_road and all(abs(a) > np.pi / 2 for a in self.local_angles)


def lanes_at(
    lanes: list[AbstractLane], position: np.ndarray, heading: float, margin: float = 0.0
) -> LaneHit:
    """The lanes whose surface (widened by ``margin``) contains ``position``, and the heading
    relative to each."""
    hits: list[AbstractLane] = []
    angles: list[float] = []
    for lane in lanes:
        lon, lat = local_coordinates(lane, position)
        if on_lane(lane, lon, lat, margin):
            hits.append(lane)
            angles.append(float(wrap_to_pi(heading - lane.heading_at(float(lon)))))
    return LaneHit(tuple(hits), tuple(angles))
