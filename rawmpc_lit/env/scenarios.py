"""The scenario suite (DESIGN §2): one class per task, each a highway-env task plus a route.

Every episode is determined by its seed: highway-env draws all traffic from ``env.np_random``,
and so do the additions here (obstacle placement, the lead car's braking time).
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from highway_env.envs.exit_env import ExitEnv
from highway_env.envs.highway_env import HighwayEnvFast
from highway_env.envs.intersection_env import IntersectionEnv
from highway_env.envs.merge_env import MergeEnv
from highway_env.envs.racetrack_env import RacetrackEnv
from highway_env.envs.roundabout_env import RoundaboutEnv
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.behavior import IDMVehicle
from highway_env.vehicle.objects import Obstacle

from rawmpc_lit.env.driving import DrivingScenario
from rawmpc_lit.env.regulation import FastRegulatedRoad
from rawmpc_lit.env.route import Route
from rawmpc_lit.env.vehicles import SuddenBrakingVehicle


def _path_route(
    env: DrivingScenario,
    destination: str,
    goal_lane: int,
    goal_longitudinal: float,
    lanes: tuple[int | None, ...] | None = None,
) -> Route:
    """The shortest route from the ego's lane to ``destination`` (a node of the network)."""
    ego = env.vehicle
    start, end, _ = ego.lane_index
    nodes = [start, *env.road.network.shortest_path(end, destination)]
    start_lon, _ = ego.lane.local_coordinates(ego.position)
    return Route.from_nodes(nodes, goal_lane, goal_longitudinal, start_lon, lanes)


def _set_speed_limits(network: RoadNetwork, limit: float) -> None:
    for lanes in (lane for tos in network.graph.values() for lane in tos.values()):
        for lane in lanes:
            lane.speed_limit = limit


class HighwayScenario(DrivingScenario, HighwayEnvFast):
    """Dense multi-lane traffic in which a share of drivers cut in aggressively."""

    base_env_id = "highway-fast-v0"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "lanes_count": 4,
                "vehicles_count": 20,
                "vehicles_density": 1.3,
                "road_length": 2000.0,
                "route_length": 600.0,
                "time_limit": 40.0,
                "aggressive_share": 0.3,
            }
        )
        return config

    def _create_road(self) -> None:
        self.road = Road(
            network=RoadNetwork.straight_road_network(
                self.config["lanes_count"], length=self.config["road_length"], speed_limit=30
            ),
            np_random=self.np_random,
            record_history=self.config["show_trajectories"],
        )

    def _create_vehicles(self) -> None:
        super()._create_vehicles()
        for vehicle in self.road.vehicles:
            if (
                isinstance(vehicle, IDMVehicle)
                and self.np_random.uniform() < self.config["aggressive_share"]
            ):
                vehicle.POLITENESS = 0.0
                vehicle.LANE_CHANGE_MIN_ACC_GAIN = 0.05
                vehicle.LANE_CHANGE_MAX_BRAKING_IMPOSED = 6.0
                vehicle.TIME_WANTED = 0.8

    def _make_route(self) -> Route:
        ego = self.vehicle
        start_lon, _ = ego.lane.local_coordinates(ego.position)
        goal = min(start_lon + self.config["route_length"], ego.lane.length - 1.0)
        return Route(((ego.lane_index[0], ego.lane_index[1]),), ego.lane_index[2], goal, start_lon)

    def _lane_objects_between(self, lane_index, start: float, end: float) -> list:
        lane = self.road.network.get_lane(lane_index)
        return [
            v
            for v in self.road.vehicles
            if v is not self.vehicle
            and v.lane_index == lane_index
            and start <= lane.local_coordinates(v.position)[0] <= end
        ]


class ConstructionZoneScenario(HighwayScenario):
    """A lane closed by a row of barriers some way ahead: traffic and the ego must detour."""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "vehicles_count": 12,
                "route_length": 400.0,
                "zone_distance": [80.0, 160.0],
                "zone_length": 40.0,
                "barrier_spacing": 4.0,
                "block_ego_lane_probability": 0.7,
            }
        )
        return config

    def _create_vehicles(self) -> None:
        super()._create_vehicles()
        ego = self.vehicle
        lanes = self.config["lanes_count"]
        lane_id = (
            ego.lane_index[2]
            if self.np_random.uniform() < self.config["block_ego_lane_probability"]
            else int(self.np_random.integers(lanes))
        )
        lane_index = (ego.lane_index[0], ego.lane_index[1], lane_id)
        lane = self.road.network.get_lane(lane_index)
        ego_lon, _ = lane.local_coordinates(ego.position)
        start = ego_lon + self.np_random.uniform(*self.config["zone_distance"])
        end = start + self.config["zone_length"]
        for v in self._lane_objects_between(lane_index, start - 20.0, end + 5.0):
            self.road.vehicles.remove(v)
        for lon in np.arange(start, end + 1e-6, self.config["barrier_spacing"]):
            barrier = Obstacle(self.road, lane.position(lon, 0.0), lane.heading_at(lon))
            self.road.objects.append(barrier)
        self.zone = (lane_index, float(start), float(end))


class EmergencyBrakeScenario(HighwayScenario):
    """A lead car in the ego's lane brakes hard to a stop at a random time."""

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "vehicles_count": 12,
                "route_length": 500.0,
                "lead_gap": [25.0, 40.0],
                "brake_time": [3.0, 10.0],
                "brake_deceleration": 8.0,
            }
        )
        return config

    def _create_vehicles(self) -> None:
        super()._create_vehicles()
        ego = self.vehicle
        lane = ego.lane
        ego_lon, _ = lane.local_coordinates(ego.position)
        lead_lon = ego_lon + self.np_random.uniform(*self.config["lead_gap"])
        for v in self._lane_objects_between(ego.lane_index, ego_lon, lead_lon + 30.0):
            self.road.vehicles.remove(v)
        self.lead = SuddenBrakingVehicle(
            self.road,
            lane.position(lead_lon, 0.0),
            lane.heading_at(lead_lon),
            ego.speed,
            target_speed=ego.speed,
            brake_time=float(self.np_random.uniform(*self.config["brake_time"])),
            brake_deceleration=self.config["brake_deceleration"],
        )
        self.road.vehicles.append(self.lead)


class MergeScenario(DrivingScenario, MergeEnv):
    """Highway with an on-ramp whose car merges in front of the ego."""

    base_env_id = "merge-v0"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update({"time_limit": 25.0, "goal_longitudinal": 140.0, "speed_limit": 30.0})
        return config

    def _make_road(self) -> None:
        super()._make_road()
        _set_speed_limits(self.road.network, self.config["speed_limit"])

    def _make_route(self) -> Route:
        ego = self.vehicle
        start_lon, _ = ego.lane.local_coordinates(ego.position)
        return Route.from_nodes(
            ["a", "b", "c", "d"], ego.lane_index[2], self.config["goal_longitudinal"], start_lon
        )


class ExitScenario(DrivingScenario, ExitEnv):
    """Multi-lane highway; the ego must cross to the right and take the exit."""

    base_env_id = "exit-v0"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {"lanes_count": 4, "time_limit": 35.0, "goal_longitudinal": 100.0, "speed_limit": 26.0}
        )
        return config

    def _create_road(self, *args, **kwargs) -> None:
        super()._create_road(*args, **kwargs)
        _set_speed_limits(self.road.network, self.config["speed_limit"])

    def _make_route(self) -> Route:
        lanes = self.config["lanes_count"]
        return _path_route(self, "exit", 0, self.config["goal_longitudinal"], (lanes - 1, lanes, 0))

    def _is_success(self) -> bool:
        return bool(self.route_tracker.complete and not any(self.event_counts.values()))


class IntersectionScenario(DrivingScenario, IntersectionEnv):
    """Unsignalised crossing; the ego comes from a minor road and must give way."""

    base_env_id = "intersection-v0"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update(
            {
                "time_limit": 25.0,
                "destination": "o1",
                "goal_longitudinal": 40.0,
                "other_vehicles_type": "rawmpc_lit.env.vehicles.IntersectionVehicle",
            }
        )
        return config

    def _make_road(self) -> None:
        super()._make_road()
        slow = self.road
        self.road = FastRegulatedRoad(
            network=slow.network,
            np_random=slow.np_random,
            record_history=slow.record_history,
            neighbour_vehicles_connected_lanes=slow.neighbour_vehicles_connected_lanes,
        )

    def _make_route(self) -> Route:
        return _path_route(self, self.config["destination"], 0, self.config["goal_longitudinal"])


class RoundaboutScenario(DrivingScenario, RoundaboutEnv):
    """Two-lane roundabout entered from the south, left at the north exit."""

    base_env_id = "roundabout-v0"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update({"time_limit": 25.0, "destination": "nxr", "goal_longitudinal": 40.0})
        return config

    def _make_route(self) -> Route:
        return _path_route(self, self.config["destination"], 0, self.config["goal_longitudinal"])


class RacetrackScenario(DrivingScenario, RacetrackEnv):
    """A closed two-lane circuit of tight curves, driven for ``lap_share`` of a lap."""

    base_env_id = "racetrack-v0"

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        config.update({"time_limit": 90.0, "other_vehicles": 4, "lap_share": 0.9})
        return config

    def _make_route(self) -> Route:
        graph = self.road.network.graph
        ego = self.vehicle
        nodes = [ego.lane_index[0]]
        while len(nodes) == 1 or nodes[-1] != nodes[0]:
            nodes.append(next(iter(graph[nodes[-1]])))
        lengths = [graph[f][t][0].length for f, t in pairwise(nodes)]
        start_lon, _ = ego.lane.local_coordinates(ego.position)
        target = start_lon + self.config["lap_share"] * sum(lengths)
        covered = np.cumsum(lengths)
        last = int(np.searchsorted(covered, target))
        goal_lon = target - (covered[last - 1] if last else 0.0)
        return Route.from_nodes(nodes[: last + 2], 0, float(goal_lon), start_lon)
