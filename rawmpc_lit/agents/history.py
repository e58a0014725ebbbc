"""Per-env observation histories: the context the world model conditions on."""

from __future__ import annotations

import numpy as np
import torch

from rawmpc_lit.planning.predictors import History


class HistoryTracker:
    """The last ``length`` observations and the actions between them, for ``num_envs`` envs.

    At an episode's start the history is its first observation repeated (with zero actions):
    the world model always sees ``length`` steps.
    """

    def __init__(self, num_envs: int, length: int) -> None:
        self.num_envs, self.length = num_envs, length
        self.bev: np.ndarray | None = None
        self.ego: np.ndarray | None = None
        self.actions = np.zeros((num_envs, length - 1, 3), dtype=np.float32)

    def observe(self, bev: np.ndarray, ego: np.ndarray, new_episode: np.ndarray) -> None:
        """Append the current observations ``(num_envs, ...)``; restart those in ``new_episode``."""
        if self.bev is None:
            self.bev = np.repeat(bev[:, None], self.length, axis=1).astype(np.float32)
            self.ego = np.repeat(ego[:, None], self.length, axis=1).astype(np.float32)
            return
        self.bev = np.concatenate([self.bev[:, 1:], bev[:, None]], axis=1)
        self.ego = np.concatenate([self.ego[:, 1:], ego[:, None]], axis=1)
        restart = np.flatnonzero(new_episode)
        self.bev[restart] = bev[restart, None]
        self.ego[restart] = ego[restart, None]
        self.actions[restart] = 0.0

    def act(self, actions: np.ndarray) -> None:
        """Record the actions executed from the current observations."""
        if self.length > 1:
            self.actions = np.concatenate([self.actions[:, 1:], actions[:, None]], axis=1)

    def batch(self, envs: np.ndarray | None = None) -> History:
        if self.bev is None:
            raise RuntimeError("no observation yet")
        idx = slice(None) if envs is None else envs
        return History(
            torch.from_numpy(self.bev[idx]),
            torch.from_numpy(self.ego[idx]),
            torch.from_numpy(self.actions[idx]),
        )
