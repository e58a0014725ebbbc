"""``InteractionDataModule``: warm-up clips and online interaction in a replay buffer (Sec. 3.2).

The total sample budget is fixed (as in Table 8): ``warmup_ratio`` of it are frames logged by the
IDM/MOBIL driver (event targets forced to zero), the rest are collected online, in equal shares
before every training epoch, with the current world model through the parallel collector. Each
collection starts fresh episodes (the envs are reset), so no episode spans two collections. Each
epoch runs a fixed number of optimisation steps on padded windows sampled from the buffer: one
anchored on every frame with a next one, its history padded at the episode's start as the agent's
is, its future past the episode's end masked (``ReplayBuffer.sample``). With ``val_share`` (ours;
0, the paper's, by default) each episode is held out of training with that probability and the
world model is scored on its windows after every epoch (``val/*`` in the logs).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset

from rawmpc_lit.env.collector import (
    Branch,
    ParallelCollector,
    Policy,
    Rollout,
    Scenario,
    expert_policy,
    worker_layout,
)
from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.env.raster import RasterSpec
from rawmpc_lit.lit.replay import ReplayBuffer


def add_rollout(
    buffer: ReplayBuffer,
    rollout: Rollout,
    episode_ids: np.ndarray,
    next_id: int,
    warmup: bool,
    history: int,
    held_out: Callable[[int, int], bool] | None = None,
) -> int:
    """Store a collector rollout as episode pieces; ``episode_ids`` (per env, updated in place)
    continue across calls. Returns the next unused episode id. ``held_out(env, ordinal)``: whether
    the ``ordinal``-th episode of ``env`` in this rollout (0: the one it begins with) is held out
    (``ReplayBuffer.add``); a branch goes with the episode it branches from, whose frames it
    copies. None: no episode is.

    The rollout's ``events[t]`` happened on the way into the next frame, so they are stored with
    it; an episode's final frame comes from ``rollout.final_obs``. Each counterfactual branch is
    an episode of its own: the ``history`` frames up to its start (fewer at an episode's start),
    copied from the rollout, then the branch.
    """
    steps, envs = rollout.actions.shape[:2]
    held_out = held_out or (lambda env, ordinal: False)
    for branch in rollout.branches:
        ordinal = sum(e == branch.env and step < branch.t for step, e in rollout.final_obs)
        frames = branch_frames(rollout, branch, history)
        buffer.add(next_id, frames, warmup=warmup, held_out=held_out(branch.env, ordinal))
        next_id += 1
    for env in range(envs):
        start = ordinal = 0
        for t in range(steps + 1):
            ended = (t - 1, env) in rollout.final_obs
            if t < steps and not ended:
                continue
            frames = _piece(rollout, env, start, t)
            if ended:
                final = rollout.final_obs[(t - 1, env)]
                for key in ("bev", "seg", "ego"):
                    frames[key] = np.concatenate([frames[key], final[key][None]])
                frames["actions"] = np.concatenate(
                    [frames["actions"], np.zeros((1, 3), np.float32)]
                )
                frames["events"] = np.concatenate(
                    [frames["events"], rollout.events[t - 1, env][None]]
                )
            if len(frames["bev"]):
                episode = int(episode_ids[env])
                buffer.add(episode, frames, warmup=warmup, held_out=held_out(env, ordinal))
            if ended:
                episode_ids[env] = next_id
                next_id += 1
                ordinal += 1
            start = t
    return next_id


def held_out_episodes(share: float, seed: int, collection: int) -> Callable[[int, int], bool]:
    """``add_rollout``'s ``held_out`` for one collection: each episode with probability
    ``share``, drawn by a generator seeded with (``seed``, ``collection``, env, ordinal), so that a
    rerun holds out the same episodes."""

    def held_out(env: int, ordinal: int) -> bool:
        if share <= 0:
            return False
        return np.random.default_rng([seed, collection, env, ordinal]).random() < share

    return held_out


def _piece(rollout: Rollout, env: int, start: int, stop: int) -> dict[str, np.ndarray]:
    """Steps ``start`` to ``stop - 1`` of ``env`` as the buffer stores them: each frame with the
    action taken from it and the events on the way into it (none into the first: it starts the
    piece)."""
    frames = {key: rollout.obs[key][start:stop, env] for key in ("bev", "seg", "ego")}
    frames["actions"] = rollout.actions[start:stop, env]
    frames["events"] = np.zeros((stop - start, len(EVENT_TYPES)), dtype=np.float32)
    frames["events"][1:] = rollout.events[start : stop - 1, env]
    return frames


def branch_frames(rollout: Rollout, branch: Branch, history: int) -> dict[str, np.ndarray]:
    """The frames of ``branch``'s episode: up to ``history`` frames of its env's episode, ending
    at the state it starts from (with the actions taken between them and the branch's first),
    then the branch's own."""
    t, env = branch.t, branch.env
    ends = [step for step, e in rollout.final_obs if e == env and step < t]
    start = max(max(ends, default=-1) + 1, t - history + 1)
    head = _piece(rollout, env, start, t + 1)
    frames = {key: np.concatenate([head[key], branch.obs[key]]) for key in ("bev", "seg", "ego")}
    frames["actions"] = np.concatenate(  # from frame t the branch's own actions are taken
        [head["actions"][:-1], branch.actions, np.zeros((1, 3), np.float32)]
    )
    frames["events"] = np.concatenate([head["events"], branch.events])
    return frames


class WindowStream(IterableDataset):
    """``steps`` batches of windows, each drawn from the buffer when it is asked for (so that
    frames collected after the loader was built are sampled too). ``padded_history``: see
    ``ReplayBuffer.sample``. ``held_out``: windows of the held-out episodes; none while the buffer
    holds none of them (a validation stream), where a training stream without windows raises."""

    def __init__(
        self,
        buffer: ReplayBuffer,
        batch: int,
        length: int,
        steps: int,
        seed: int,
        warmup_only: bool = False,
        padded_history: int | None = None,
        held_out: bool = False,
    ) -> None:
        self.buffer, self.batch, self.length, self.steps = buffer, batch, length, steps
        self.rng = np.random.default_rng(seed)
        self.warmup_only, self.padded_history = warmup_only, padded_history
        self.held_out = held_out

    def __len__(self) -> int:
        return self.steps

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        if self.held_out and not self.buffer.window_count(
            self.length, self.padded_history, held_out=True
        ):
            return
        for _ in range(self.steps):
            yield self.buffer.sample(
                self.batch,
                self.length,
                self.rng,
                self.warmup_only,
                self.padded_history,
                self.held_out,
            )


class InteractionDataModule(L.LightningDataModule):
    def __init__(
        self,
        env_id: str,
        env_config: Mapping[str, Any],
        history: int,
        horizon: int,
        budget: int,
        warmup_ratio: float,
        epochs: int,
        steps_per_epoch: int,
        batch_size: int,
        capacity: int = 10_000,
        num_envs: int = 2,
        num_workers: int | None = None,
        seed: int = 0,
        progress: bool = True,
        extra_scenarios: Sequence[Scenario] = (),
        branch_rate: float = 0.0,
        val_share: float = 0.0,
        val_batches: int = 10,
    ) -> None:
        """``num_envs`` envs collect in lock-step, stepped by at most ``num_workers`` processes
        (``worker_layout``: the processes never change the data). ``extra_scenarios``:
        ``(env_id, config)`` of other scenarios whose routes the collections mix in beside
        ``env_id``'s (``ParallelCollector``). ``branch_rate``: the expected counterfactual
        branch frames per online frame of the batch that the policy asks for (its
        ``branch_probability``); they come out of the budget, so an online collection runs the
        batch for ``1 / (1 + branch_rate)`` of its frames. ``val_share``: the chance that an episode
        is held out of training (``held_out_episodes``); ``val_batches`` batches of its windows
        score the model after each epoch."""
        super().__init__()
        if not 0.0 <= warmup_ratio < 1.0:
            raise ValueError(f"warmup_ratio must be in [0, 1), got {warmup_ratio}")
        if not 0.0 <= branch_rate <= 1.0:
            raise ValueError(f"branch_rate must be in [0, 1], got {branch_rate}")
        if not 0.0 <= val_share < 1.0:
            raise ValueError(f"val_share must be in [0, 1), got {val_share}")
        if budget < 1 or epochs < 1:
            raise ValueError("budget and epochs must be >= 1")
        self.env_id, self.env_config = env_id, dict(env_config)
        self.history, self.window = history, history + horizon
        self.budget, self.warmup_ratio, self.epochs = budget, warmup_ratio, epochs
        self.steps_per_epoch, self.batch_size = steps_per_epoch, batch_size
        self.num_workers, self.envs_per_worker = worker_layout(num_envs, num_workers)
        self.seed, self.show_progress, self.branch_rate = seed, progress, branch_rate
        self.val_share, self.val_batches = val_share, val_batches
        self.extra_scenarios = [(name, dict(config)) for name, config in extra_scenarios]
        self.buffer = ReplayBuffer(
            capacity, RasterSpec.from_config(self.env_config.get("observation", {})).shape
        )
        self.collected = {"warmup": 0, "online": 0}
        self._collector: ParallelCollector | None = None
        self._episode_ids: np.ndarray | None = None
        self._next_id = 0

    # -- collection ------------------------------------------------------------------------
    @property
    def warmup_budget(self) -> int:
        return round(self.warmup_ratio * self.budget)

    @property
    def online_per_epoch(self) -> int:
        return math.ceil(self.online_budget / self.epochs)

    @property
    def online_budget(self) -> int:
        return self.budget - self.warmup_budget

    @property
    def progress(self) -> float:
        """Share of the online budget collected so far."""
        return self.collected["online"] / max(self.online_budget, 1)

    def _collect(self, policy: Policy, frames: int, warmup: bool, expert: bool) -> Rollout | None:
        if frames <= 0:
            return None
        collection = self._next_id
        collector = ParallelCollector(
            self.env_id,
            self.env_config,
            self.num_workers,
            self.envs_per_worker,
            seed=self.seed + collection,
            extra_scenarios=self.extra_scenarios,
            overrides={"expert_in_info": expert},
        )
        with collector:
            share = 1.0 if warmup else 1.0 / (1.0 + self.branch_rate)
            steps = math.ceil(frames * share / collector.num_envs)
            nominal = math.ceil(self.online_per_epoch * share / collector.num_envs)
            if not warmup and nominal < self.window:
                raise ValueError(
                    f"an online collection of {self.online_per_epoch} frames gives each of the "
                    f"{collector.num_envs} envs {nominal} steps, fewer than one training window "
                    f"({self.window}); raise the budget or lower the epochs"
                )
            if self._episode_ids is None or len(self._episode_ids) != collector.num_envs:
                self._episode_ids = self._next_id + np.arange(collector.num_envs)
                self._next_id += collector.num_envs
            rollout = collector.collect(policy, steps, progress=self.show_progress)
        self._next_id = add_rollout(
            self.buffer,
            rollout,
            self._episode_ids,
            self._next_id,
            warmup,
            self.history,
            held_out_episodes(self.val_share, self.seed, collection),
        )
        # A new collector starts new episodes: the next call must not continue these ones.
        self._episode_ids = self._next_id + np.arange(len(self._episode_ids))
        self._next_id += len(self._episode_ids)
        self.collected["warmup" if warmup else "online"] += rollout.num_steps
        if rollout.branches:  # out of the online budget
            self.collected["online"] += rollout.branch_steps
            self.collected["branches"] = self.collected.get("branches", 0) + rollout.branch_steps
        return rollout

    def warm_up(self) -> None:
        """Log the IDM/MOBIL driver's clips (once)."""
        if not self.collected["warmup"]:
            self._collect(expert_policy, self.warmup_budget, warmup=True, expert=True)

    def collect_online(self, policy: Policy) -> Rollout | None:
        """One epoch's share of online interaction (never beyond the budget)."""
        remaining = self.online_budget - self.collected["online"]  # < 0 if branches ran over
        return self._collect(
            policy, min(self.online_per_epoch, remaining), warmup=False, expert=False
        )

    # -- Lightning -------------------------------------------------------------------------
    def train_dataloader(self) -> DataLoader:
        return self._windows(self.steps_per_epoch, self.seed, held_out=False)

    def val_dataloader(self) -> DataLoader:
        return self._windows(self.val_batches, self.seed + 1, held_out=True)

    def _windows(self, steps: int, seed: int, held_out: bool) -> DataLoader:
        """``steps`` batches of padded windows, of the held-out episodes or of the others."""
        stream = WindowStream(
            self.buffer,
            self.batch_size,
            self.window,
            steps,
            seed,
            padded_history=self.history,
            held_out=held_out,
        )
        return DataLoader(stream, batch_size=None)

    def state_dict(self) -> dict[str, Any]:
        return {"collected": dict(self.collected), "next_id": self._next_id}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.collected = dict(state["collected"])
        self._next_id = state["next_id"]

    def save_buffer(self, path: Path) -> None:
        self.buffer.save(path)

    def load_buffer(self, path: Path) -> None:
        self.buffer = ReplayBuffer.load(path)


class OnlineCollection(L.Callback):
    """Before every training epoch: collect that epoch's online share with the current model."""

    def __init__(self, make_policy: Callable[[Any], Any], buffer_path: Path | None = None) -> None:
        self.make_policy = make_policy
        self.buffer_path = buffer_path
        self.modes: dict[str, int] = {}

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        data: InteractionDataModule = trainer.datamodule
        policy = self.make_policy(pl_module)
        policy.progress = data.progress
        policy.progress_per_frame = 1.0 / max(data.online_budget, 1)
        data.collect_online(policy)
        for mode, count in getattr(policy, "mode_counts", {}).items():
            self.modes[mode] = self.modes.get(mode, 0) + count
        pl_module.log_dict(
            {f"collect/{k}_frames": float(v) for k, v in data.collected.items()}, on_epoch=True
        )

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self.buffer_path is not None:
            trainer.datamodule.save_buffer(self.buffer_path)
