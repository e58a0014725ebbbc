"""Routes: the road segments from the ego's start to its goal ``p*``, and progress along them.

A route is a sequence of roads ``(from, to)`` of the network. Progress is the arc length travelled
along it, measured on the lane the ego is on (normalised to the reference lane's length, so that
inner and outer lanes of a curve count the same), and never decreases. The route is complete when
the progress reaches the goal's.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import pairwise

import numpy as np
from highway_env.road.road import RoadNetwork

from rawmpc_lit.env import geometry


@dataclass(frozen=True)
class Route:
    roads: tuple[tuple[str, str], ...]
    goal_lane: int
    """Lane id (on the last road) on which the goal lies."""
    goal_longitudinal: float
    """Longitudinal position of the goal on that lane [m]."""
    start_longitudinal: float = 0.0
    """Where the ego starts on the first road [m]; progress is counted from there."""
    lanes: tuple[int | None, ...] | None = None
    """Per road, the lane a driver should aim for (``None``: any); the IDM/MOBIL expert plans
    its lane changes with it, as highway-env routes do."""

    def __post_init__(self) -> None:
        if not self.roads:
            raise ValueError("a route needs at least one road")
        if self.lanes is not None and len(self.lanes) != len(self.roads):
            raise ValueError("a route needs one lane hint per road")

    @classmethod
    def from_nodes(
        cls,
        nodes: list[str],
        goal_lane: int,
        goal_longitudinal: float,
        start: float,
        lanes: tuple[int | None, ...] | None = None,
    ) -> Route:
        roads = tuple(pairwise(nodes))
        return cls(roads, goal_lane, goal_longitudinal, start, lanes)

    def lane_indices(self) -> list[tuple[str, str, int | None]]:
        """The route as highway-env lane indices (its ``Route`` type)."""
        lanes = self.lanes or (None,) * len(self.roads)
        return [(frm, to, lane) for (frm, to), lane in zip(self.roads, lanes, strict=True)]


class RouteTracker:
    """Follows the ego along a route; reports progress [m], completion and the goal point."""

    def __init__(self, network: RoadNetwork, route: Route, lookahead: int = 2) -> None:
        for frm, to in route.roads:
            if frm not in network.graph or to not in network.graph[frm]:
                raise ValueError(f"route road {frm}->{to} is not in the road network")
        self.network = network
        self.route = route
        self.lookahead = lookahead
        reference = [network.graph[f][t][0] for f, t in route.roads]
        self._ref_lengths = np.array([lane.length for lane in reference])
        self._offsets = np.concatenate([[0.0], np.cumsum(self._ref_lengths)[:-1]])
        last = network.graph[route.roads[-1][0]][route.roads[-1][1]][route.goal_lane]
        self.goal = last.position(route.goal_longitudinal, 0.0)
        goal_ref = route.goal_longitudinal * self._ref_lengths[-1] / last.length
        self.length = float(self._offsets[-1] + goal_ref - route.start_longitudinal)
        if self.length <= 0:
            raise ValueError("the route's goal lies behind its start")
        self.segment = 0
        self.progress = 0.0

    def _progress_on(self, index: int, position: np.ndarray) -> float | None:
        frm, to = self.route.roads[index]
        best: tuple[float, float] | None = None
        for lane in self.network.graph[frm][to]:
            lon, lat = geometry.local_coordinates(lane, position)
            near = -1.0 <= lon <= lane.length + 1.0 and abs(lat) <= lane.width
            if near and (best is None or abs(lat) < best[1]):
                best = (float(np.clip(lon, 0, lane.length)) / lane.length, abs(float(lat)))
        if best is None:
            return None
        along = self._offsets[index] + best[0] * self._ref_lengths[index]
        return float(along - self.route.start_longitudinal)

    def update(self, position: np.ndarray) -> float:
        """Advance with the ego at ``position``; return the progress [m] (monotone)."""
        last = min(self.segment + self.lookahead, len(self.route.roads) - 1)
        for index in range(last, self.segment - 1, -1):
            along = self._progress_on(index, position)
            if along is not None:
                self.segment = index
                self.progress = max(self.progress, min(along, self.length))
                break
        return self.progress

    @property
    def completion(self) -> float:
        """Route completion in [0, 1]."""
        return self.progress / self.length

    @property
    def complete(self) -> bool:
        return self.progress >= self.length - 1e-6
