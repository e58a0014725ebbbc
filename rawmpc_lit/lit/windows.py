"""Training windows (``history`` observed steps + ``H`` future steps) cut from driven episodes."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from rawmpc_lit.env.events import EVENT_TYPES

Episode = dict[str, np.ndarray]


def drive_episode(
    env, policy: Callable[[dict, dict], np.ndarray], steps: int, seed: int
) -> Episode:
    """``steps`` steps of ``policy(obs, info)`` (stopping early if the episode ends).

    Returns ``bev``, ``seg``, ``ego``, ``events`` for the ``T + 1`` observations (``events[j]``
    happened on the way into observation ``j``; none before the first) and the ``T`` ``actions``.
    """
    obs, info = env.reset(seed=seed)
    frames = {key: [obs[key]] for key in ("bev", "seg", "ego")}
    events, actions = [np.zeros(len(EVENT_TYPES), dtype=np.float32)], []
    for _ in range(steps):
        action = np.asarray(policy(obs, info), dtype=np.float32)
        obs, _, terminated, truncated, info = env.step(action)
        for key in frames:
            frames[key].append(obs[key])
        events.append(np.array([info["events"][name] for name in EVENT_TYPES], dtype=np.float32))
        actions.append(action)
        if terminated or truncated:
            break
    episode = {key: np.stack(value) for key, value in frames.items()}
    episode["events"] = np.stack(events)
    episode["actions"] = np.stack(actions)
    return episode


def episode_windows(episode: Episode, history: int, horizon: int) -> dict[str, torch.Tensor]:
    """Every window of ``history + horizon`` consecutive steps of one episode, batched."""
    length = history + horizon
    starts = range(len(episode["bev"]) - length + 1)
    if not starts:
        raise ValueError(
            f"episode of {len(episode['bev'])} steps is shorter than a window ({length})"
        )
    out = {
        key: np.stack([episode[key][s : s + length] for s in starts])
        for key in ("bev", "seg", "ego", "events")
    }
    out["actions"] = np.stack([episode["actions"][s : s + length - 1] for s in starts])
    return {key: torch.from_numpy(value) for key, value in out.items()}


def as_frames(episode: Episode) -> dict[str, np.ndarray]:
    """An episode from ``drive_episode`` as replay-buffer frames: one action per frame (the last
    frame, where the episode stopped, gets a zero action that no window uses)."""
    actions = np.concatenate([episode["actions"], np.zeros((1, 3), dtype=np.float32)])
    return {**{k: episode[k] for k in ("bev", "seg", "ego", "events")}, "actions": actions}
