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


def clamped_offsets(
    before: np.ndarray, after: np.ndarray, lead: int, length: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Frame offsets of windows anchored on frames with ``before`` / ``after`` ``(n,)`` frames of
    their episode before / after them: position ``j`` of a window holds offset ``j - (lead - 1)``
    from its anchor, clamped into the episode (its first frame repeats before it, its last after
    it, as the agent's history repeats an episode's first observation).

    Returns the offsets ``(n, length)``, the ``mask`` of positions that hold their own frame, and
    ``acting`` ``(n, length - 1)``: whether an executed action leads from position ``j`` to
    ``j + 1`` (clamped positions get a zero action).
    """
    wanted = np.arange(length) - (lead - 1)
    offsets = np.clip(wanted, -before[:, None], after[:, None])
    return offsets, offsets == wanted, np.diff(offsets, axis=1) == 1


def episode_windows(
    episode: Episode, history: int, horizon: int, padded: bool = False
) -> dict[str, torch.Tensor]:
    """Windows of ``history + horizon`` steps of one episode, batched, with their ``mask`` (see
    ``clamped_offsets``). By default every window of consecutive steps; ``padded``: one window
    anchored (as its current, last observed step) on every step with a next one, its history
    padded before the episode's start and its future past the end, as ``ReplayBuffer.sample``
    pads them."""
    length = history + horizon
    steps = len(episode["bev"])
    if padded:
        anchors, lead = np.arange(steps - 1), history
    else:
        anchors, lead = np.arange(steps - length + 1), 1
    if not len(anchors):
        raise ValueError(f"episode of {steps} steps holds no window of {length} steps")
    offsets, mask, acting = clamped_offsets(anchors, steps - 1 - anchors, lead, length)
    index = anchors[:, None] + offsets
    out = {key: episode[key][index] for key in ("bev", "seg", "ego")}
    out["events"] = episode["events"][index] * mask[..., None]
    actions = np.concatenate([episode["actions"], np.zeros((1, 3), np.float32)])
    out["actions"] = actions[index[:, :-1]] * acting[..., None]
    out["mask"] = mask
    return {key: torch.from_numpy(value) for key, value in out.items()}


def as_frames(episode: Episode) -> dict[str, np.ndarray]:
    """An episode from ``drive_episode`` as replay-buffer frames: one action per frame (the last
    frame, where the episode stopped, gets a zero action that no window uses)."""
    actions = np.concatenate([episode["actions"], np.zeros((1, 3), dtype=np.float32)])
    return {**{k: episode[k] for k in ("bev", "seg", "ego", "events")}, "actions": actions}
