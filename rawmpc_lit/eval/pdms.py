"""NAVSIM-style PDMS on short non-reactive rollouts from logged states (paper Table 2).

1. Logging: highway-env's IDM/MOBIL driver drives a held-out route; at ``start`` policy steps in,
   the scenario is copied, and the other vehicles' states are logged at every simulation frame
   for the rest of the window.
2. Rollout: in a copy of that state every other vehicle replays its log (``ReplayVehicle``:
   non-reactive, as NAVSIM's agents); the agent first sees the ``history - 1`` logged steps before
   ``start`` (the logged actions are executed; its own are discarded), then drives ``steps``
   policy steps (4 s) on its own.
3. Scores per rollout (``metrics``): NC (vehicle collision 0, static object only 1/2), DAC (any
   corner of the ego off the drivable area), EP (own route progress over the reference
   planner's, the oracle's, from the same state), TTC (constant-velocity projections of the ego
   and the others at 0, .3, .6, .9 s overlap with an object ahead, checked every step) and C
   (comfort bounds on the whole rollout).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from highway_env import utils
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from rawmpc_lit.agents.base import Agent
from rawmpc_lit.env import geometry
from rawmpc_lit.env.driving import DrivingScenario
from rawmpc_lit.env.observation import to_frame
from rawmpc_lit.eval import metrics


class ReplayVehicle(Vehicle):
    """A vehicle that follows a logged trajectory and ignores everyone (non-reactive)."""

    def __init__(self, road: Road, like: Vehicle, states: np.ndarray) -> None:
        super().__init__(road, like.position, like.heading, like.speed)
        self.LENGTH, self.WIDTH, self.diagonal = like.LENGTH, like.WIDTH, like.diagonal
        self.route = getattr(like, "route", None)  # scenarios that remove arrived cars read it
        self.states = states
        self.frame = 0

    def act(self, action: dict | str | None = None) -> None:
        """Replays; decides nothing."""

    def step(self, dt: float) -> None:
        if self.frame < len(self.states):
            x, y, heading, speed = self.states[self.frame]
            self.position = np.array([x, y], dtype=np.float64)
            self.heading, self.speed = float(heading), float(speed)
        self.frame += 1
        self.on_state_update()


@dataclass
class LoggedState:
    """A copy of the scenario ``history - 1`` steps before the start, the logged actions from
    there, and the other vehicles' logged states (per frame) from there."""

    snapshot: DrivingScenario
    actions: np.ndarray
    """``(history - 1, 3)`` the logged actions executed before the agent takes over."""
    traffic: dict[int, np.ndarray]
    """``id`` of a vehicle in ``snapshot`` -> ``(F, 4)`` x, y, heading, speed per frame."""


def copy_scenario(env: DrivingScenario, memo: dict | None = None) -> DrivingScenario:
    """A deep copy sharing the immutable geometry (and no frame callbacks)."""
    memo = {} if memo is None else memo
    memo.update({id(env.road.network): env.road.network, id(env.tiles): env.tiles})
    memo[id(env.frame_callbacks)] = []
    return copy.deepcopy(env, memo)


def log_state(env, seed: int, start: int, history: int, steps: int) -> LoggedState | None:
    """Drive the expert on route ``seed`` (``env`` made with ``expert_in_info``); ``None`` if the
    route ends before ``start + steps``."""
    if start < history - 1:
        raise ValueError(f"start ({start}) must leave room for a history of {history}")
    _, info = env.reset(seed=seed)
    u: DrivingScenario = env.unwrapped
    snapshot_step = start - (history - 1)
    actions, logs, mapping = [], {}, {}

    def record(scenario: DrivingScenario) -> None:
        for vehicle in scenario.road.vehicles:
            if id(vehicle) in mapping:
                state = [*vehicle.position, vehicle.heading, vehicle.speed]
                logs[id(vehicle)].append(state)

    snapshot = None
    for t in range(start + steps):
        if t == snapshot_step:
            memo: dict = {}
            snapshot = copy_scenario(u, memo)
            for vehicle in u.road.vehicles:
                if vehicle is not u.vehicle:
                    mapping[id(vehicle)] = id(memo[id(vehicle)])
                    logs[id(vehicle)] = []
            u.frame_callbacks.append(record)
        action = np.asarray(info["expert_action"], dtype=np.float32)
        if t >= snapshot_step:
            actions.append(action)
        _, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            return None
    traffic = {mapping[k]: np.array(v, dtype=np.float64).reshape(-1, 4) for k, v in logs.items()}
    return LoggedState(snapshot, np.stack(actions[: history - 1]).reshape(-1, 3), traffic)


def replay_copy(state: LoggedState) -> DrivingScenario:
    """A fresh copy of the logged state with every other vehicle replaying its log."""
    memo: dict = {}
    sim = copy_scenario(state.snapshot, memo)
    replaced = []
    for vehicle in sim.road.vehicles:
        original = next((k for k, v in memo.items() if v is vehicle), None)
        log = state.traffic.get(original) if original is not None else None
        replaced.append(vehicle if log is None else ReplayVehicle(sim.road, vehicle, log))
    sim.road.vehicles[:] = replaced
    return sim


def ttc_hit(sim: DrivingScenario, horizons: tuple[float, ...] = metrics.TTC_HORIZONS_S) -> bool:
    """Whether the ego, projected at constant velocity, overlaps an object ahead of it."""
    ego = sim.vehicle
    others = [o for o in [*sim.road.vehicles, *sim.road.objects] if o is not ego and o.collidable]
    ego_polygon = ego.polygon()
    for other in others:
        if to_frame(ego.position, float(ego.heading), other.position)[0] <= 0:
            continue  # behind the ego
        other_polygon = other.polygon()
        for t in horizons:
            shift_ego = ego.velocity * t
            shift_other = other.velocity * t if hasattr(other, "velocity") else np.zeros(2)
            if utils.are_polygons_intersecting(
                ego_polygon + shift_ego, other_polygon + shift_other, np.zeros(2), np.zeros(2)
            )[0]:
                return True
    return False


def corners_on_road(sim: DrivingScenario) -> np.ndarray:
    ego = sim.vehicle
    lanes = sim.event_monitor.lanes
    return np.array(
        [geometry.lanes_at(lanes, c, float(ego.heading)).on_road for c in ego.polygon()[:4]]
    )


@dataclass
class Rollout:
    progress: float
    vehicle_collision: bool
    static_collision: bool
    corners_on_road: np.ndarray
    ttc_hits: np.ndarray
    frames: np.ndarray
    frame_dt: float


def rollout(agent: Agent, state: LoggedState, steps: int) -> Rollout:
    """The agent's ``steps`` policy steps from the logged state, other vehicles replaying."""
    sim = replay_copy(state)
    sim.config["record_frames"] = True
    agent.reset(sim)
    obs = sim.observation_type.observe()
    info = sim._info(obs)
    for action in state.actions:
        agent.act(obs, info)  # the agent sees the logged steps before it takes over
        obs, _, _, _, info = sim.step(action)
    start = sim.route_tracker.progress
    frames, corners, hits = [], [], []
    vehicle_collision = static_collision = False
    for _ in range(steps):
        obs, _, terminated, truncated, info = sim.step(agent.act(obs, info))
        frames.append(info["frames"])
        corners.append(corners_on_road(sim))
        hits.append(ttc_hit(sim))
        vehicle_collision |= info["events"]["collision_vehicle"]
        static_collision |= info["events"]["collision_static"]
        if terminated or truncated:
            break
    return Rollout(
        progress=float(sim.route_tracker.progress - start),
        vehicle_collision=bool(vehicle_collision),
        static_collision=bool(static_collision),
        corners_on_road=np.stack(corners),
        ttc_hits=np.array(hits),
        frames=np.concatenate(frames),
        frame_dt=1.0 / sim.config["simulation_frequency"],
    )


def pdms_scores(run: Rollout, reference_progress: float) -> dict[str, float]:
    """NC, DAC, EP, TTC, C and PDMS of one rollout (``metrics``)."""
    f = run.frames.astype(np.float64)
    kin = metrics.kinematics(f[:, 0], f[:, 1], f[:, 2], f[:, 3], run.frame_dt)
    scores = {
        "nc": metrics.no_collision_score(run.vehicle_collision, run.static_collision),
        "dac": metrics.drivable_area_score(run.corners_on_road),
        "ep": metrics.ego_progress_score(run.progress, reference_progress),
        "ttc": metrics.time_to_collision_score(run.ttc_hits),
        "c": metrics.comfort_score(kin),
    }
    scores["pdms"] = metrics.pdms(**scores)
    scores["progress_m"] = run.progress
    scores["reference_progress_m"] = reference_progress
    return {k: float(v) for k, v in scores.items()}
