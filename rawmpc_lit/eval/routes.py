"""One closed-loop route: drive it with an agent, keep its trajectory, score it (Bench2Drive).

How the suite's events become Bench2Drive infractions (coefficients in ``metrics``):

- ``collision_vehicle`` / ``collision_static``: one infraction per collision (a run of colliding
  steps counts once), 0.6 / 0.65;
- ``rule_violation`` (speeding, wrong way): one traffic-rule infraction per violation, with the
  red-light coefficient 0.7 (the leaderboard's traffic-rule class);
- ``off_road``: the off-route share, the percentage of the distance driven while off the road;
- the time limit or the stuck rule ending an unfinished route: one scenario timeout, 0.7.
There are no pedestrians or stop signs in the suite. Beside them, ``ended_off_road`` and
``ended_stuck`` say whether the route ended because the ego stayed off the road, or below the
stuck speed, too long (no Bench2Drive metrics: a route cut short that way has less time to collide
in, which a collision rate alone does not show).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rawmpc_lit.agents.base import Agent
from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.eval import metrics

FRAME_FIELDS = ("x", "y", "heading", "speed", "surrounding_speed")


@dataclass
class RouteTrajectory:
    """What happened on a route: per simulation frame and per policy step."""

    frames: np.ndarray
    """``(F, 5)``: x, y, heading, speed, surrounding vehicles' mean speed (``FRAME_FIELDS``)."""
    progress: np.ndarray
    """``(T + 1,)`` route progress [m] after each policy step (0 at the start)."""
    events: np.ndarray
    """``(T + 1, 4)`` events on the way into each step (none before the first)."""
    actions: np.ndarray
    """``(T, 3)``"""
    route_length: float
    termination: str | None
    frame_dt: float

    def save(self, path: Path) -> None:
        """Write atomically (a killed run leaves no partial file)."""
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(path.name + ".partial.npz")
        np.savez_compressed(
            partial,
            frames=self.frames,
            progress=self.progress,
            events=self.events,
            actions=self.actions,
            route_length=self.route_length,
            termination=str(self.termination),
            frame_dt=self.frame_dt,
        )
        partial.replace(path)


def drive_route(agent: Agent, env: gym.Env, seed: int) -> RouteTrajectory:
    """Drive the route of ``seed`` to its end; ``env`` must be made with ``record_frames``."""
    obs, info = env.reset(seed=seed)
    agent.reset(env.unwrapped)
    frames, progress = [info["frames"]], [info["route_progress"]]
    events, actions = [np.zeros(len(EVENT_TYPES), dtype=bool)], []
    done = False
    while not done:
        action = np.asarray(agent.act(obs, info), dtype=np.float32)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        frames.append(info["frames"])
        progress.append(info["route_progress"])
        events.append(np.array([info["events"][name] for name in EVENT_TYPES]))
        actions.append(action)
    u = env.unwrapped
    return RouteTrajectory(
        frames=np.concatenate(frames),
        progress=np.array(progress, dtype=np.float64),
        events=np.stack(events),
        actions=np.stack(actions),
        route_length=float(info["route_length"]),
        termination=info["termination"],
        frame_dt=1.0 / u.config["simulation_frequency"],
    )


def onsets(fired: np.ndarray) -> int:
    """How many separate runs of ``True`` there are."""
    fired = np.asarray(fired, dtype=bool)
    return int(np.count_nonzero(fired & ~np.concatenate([[False], fired[:-1]])))


def frames_per_step(trajectory: RouteTrajectory) -> int:
    steps = len(trajectory.progress) - 1
    return (len(trajectory.frames) - 1) // steps if steps else 1


def infractions(trajectory: RouteTrajectory) -> tuple[dict[str, int], float]:
    """The Bench2Drive infraction counts and the off-route percentage of a route."""
    e = {name: trajectory.events[:, j] for j, name in enumerate(EVENT_TYPES)}
    complete = trajectory.progress[-1] >= trajectory.route_length - 1e-6
    unfinished = trajectory.termination in (None, "stuck") and not complete
    counts = {
        "collision_vehicle": onsets(e["collision_vehicle"]),
        "collision_static": onsets(e["collision_static"]),
        "red_light": onsets(e["rule_violation"]),
        "timeout": int(unfinished),
    }
    # Distance per step from the frames; a step is off route if the off-road event fired in it.
    k = frames_per_step(trajectory)
    xy = trajectory.frames[:, :2].astype(np.float64)
    per_frame = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    per_step = per_frame[: k * (len(trajectory.progress) - 1)].reshape(-1, k).sum(axis=1)
    total = per_step.sum()
    off = per_step[e["off_road"][1:].astype(bool)].sum()
    off_route_pct = float(100.0 * off / total) if total > 0 else 0.0
    return counts, min(off_route_pct, 100.0)


def route_metrics(
    trajectory: RouteTrajectory, checkpoint_spacing: float, comfort_window: int
) -> dict[str, float]:
    """RC, penalty, DS, success, efficiency, comfortness and event counts of a route, and the
    metres of it driven (``progress_m``)."""
    rc = float(np.clip(100.0 * trajectory.progress[-1] / trajectory.route_length, 0.0, 100.0))
    counts, off_route_pct = infractions(trajectory)
    out: dict[str, Any] = metrics.route_metrics(rc, counts, off_route_pct)
    f = trajectory.frames.astype(np.float64)
    k = frames_per_step(trajectory)
    frame_progress = np.concatenate([[0.0], np.repeat(trajectory.progress[1:], k)])[: len(f)]
    segments = metrics.checkpoint_segments(frame_progress, checkpoint_spacing)
    out["efficiency"] = metrics.efficiency(f[:, 3], f[:, 4], segments)
    kin = metrics.kinematics(f[:, 0], f[:, 1], f[:, 2], f[:, 3], trajectory.frame_dt)
    out["comfortness"] = 100.0 * metrics.comfortness(kin, comfort_window)
    out["off_route_pct"] = off_route_pct
    for name, count in counts.items():
        out[f"infractions/{name}"] = count
    out["collision"] = float(counts["collision_vehicle"] + counts["collision_static"] > 0)
    out["ended_off_road"] = float(trajectory.termination == "off_road")
    out["ended_stuck"] = float(trajectory.termination == "stuck")
    out["progress_m"] = max(float(trajectory.progress[-1]), 0.0)
    out["steps"] = len(trajectory.actions)
    return {name: float(value) for name, value in out.items()}
