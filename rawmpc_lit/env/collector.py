"""Parallel interaction over gymnasium's ``AsyncVectorEnv``: worker processes, each with envs.

Lock-step vector stepping waits, every step, for the slowest worker and for a round trip through
the main process. With one env per process on 2 cores that cost ~30% of the ideal speed-up here
(stragglers: highway-env step times vary with the traffic). Each worker therefore steps a small
group of envs in turn (``envs_per_worker``, a ``SyncVectorEnv`` inside the process), which evens out
the per-step load and amortises the round trip. The collector presents the
``num_workers * envs_per_worker`` envs as one flat batch.
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import partial
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv
from tqdm.auto import tqdm

from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.env.registry import make_env

Policy = Callable[[dict[str, np.ndarray], dict[str, Any]], np.ndarray]
"""Maps the batched observation and info of the previous step to a ``(num_envs, 3)`` action.

A policy may also ask for counterfactual branches: after each call, its ``branch_requests``
(``env -> (H, 3)`` plan, if it has the attribute) are run from the state that action is taken in,
in a copy of that env (``Branch``), before the batch steps on."""


def default_workers() -> int:
    """The number of cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def expert_policy(obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
    """The IDM/MOBIL expert's action (needs scenarios made with ``expert_in_info=True``)."""
    if "expert_action" not in info:
        raise KeyError("expert_policy needs the scenario config expert_in_info=True")
    return np.asarray(info["expert_action"], dtype=np.float32)


def constant_policy(action: np.ndarray) -> Policy:
    """A policy that always applies ``action`` (a (steer, throttle, brake) triple)."""
    action = np.asarray(action, dtype=np.float32)

    def policy(obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        return np.broadcast_to(action, (len(obs["ego"]), 3)).copy()

    return policy


Scenario = tuple[str, Mapping[str, Any]]
"""``(env_id, config)``."""


def scenario_per_env(scenarios: Sequence[Scenario], num_envs: int) -> list[Scenario]:
    """The scenario of each of ``num_envs`` envs: env ``i`` drives ``scenarios[i % len]``."""
    if len(scenarios) > num_envs:
        raise ValueError(f"{len(scenarios)} scenarios need at least as many envs, got {num_envs}")
    return [scenarios[i % len(scenarios)] for i in range(num_envs)]


def worker_layout(num_envs: int, max_workers: int | None = None) -> tuple[int, int]:
    """``(workers, envs_per_worker)`` that step ``num_envs`` envs: the most workers, at most
    ``max_workers`` (default: one per core), that share them out evenly. Env ``i`` is seeded
    ``seed + i`` whatever the layout, so the layout changes how fast a collection runs, never what
    it collects."""
    if num_envs < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if max_workers is not None and max_workers < 1:
        raise ValueError(f"max_workers must be >= 1, got {max_workers}")
    cap = max_workers or default_workers()
    workers = max(w for w in range(1, min(cap, num_envs) + 1) if num_envs % w == 0)
    return workers, num_envs // workers


@dataclass
class Branch:
    """A counterfactual continuation: from the state of step ``t`` of env ``env``, the frames
    ``obs`` ``(L, ...)`` reached by ``actions`` ``(L, 3)`` in a copy of the env, ``events[k]``
    on the way into ``obs[k]`` (``L`` at most the plan's length: fewer where it ended)."""

    t: int
    env: int
    obs: dict[str, np.ndarray]
    actions: np.ndarray
    events: np.ndarray


class EnvGroup(gym.Env):
    """Several scenarios stepped in turn in one process; each resets itself when its episode ends.

    Its spaces are the batched spaces of the group. It never ends as a whole: the members' rewards,
    terminations and truncations travel in ``info`` (``group_reward`` etc.). The members' info masks
    (``_key``) are dropped, or they would clash with the outer vector env's. ``final_obs`` (the
    observation that ended an episode, only present on such steps) is kept: it holds the outcome.
    """

    def __init__(self, env_fns: list[Callable[[], gym.Env]], first_env: int = 0) -> None:
        """``first_env``: the index of the first member in the collector's flat batch."""
        # No copy: the worker writes the batch into shared memory straight away.
        self.members = SyncVectorEnv(env_fns, copy=False, autoreset_mode=AutoresetMode.SAME_STEP)
        self.first_env = first_env
        self.observation_space = self.members.observation_space
        self.action_space = self.members.action_space

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        seeds = None if seed is None else [seed + i for i in range(self.members.num_envs)]
        obs, info = self.members.reset(seed=seeds, options=options)
        return obs, _without_masks(info)

    def step(self, action: np.ndarray):
        obs, reward, terminated, truncated, info = self.members.step(action)
        info = _without_masks(info)
        info.update(group_reward=reward, group_terminated=terminated, group_truncated=truncated)
        return obs, 0.0, False, False, info

    def branch(self, t: int, plans: np.ndarray, active: np.ndarray) -> list[Branch]:
        """Run each active member's plan (rows of the flat batch's ``plans`` ``(num_envs, H, 3)``)
        in a fork of it, from step ``t``; the members themselves are left as they were. A branch
        stops early where its episode would end."""
        out: list[Branch] = []
        for i, member in enumerate(self.members.envs):
            row = self.first_env + i
            if not active[row]:
                continue
            sim = member.unwrapped.fork()
            frames: dict[str, list[np.ndarray]] = {"bev": [], "seg": [], "ego": [], "events": []}
            for action in plans[row]:
                obs, _, terminated, truncated, info = sim.step(action)
                for key in ("bev", "seg", "ego"):
                    frames[key].append(np.array(obs[key]))
                frames["events"].append(
                    np.array([info["events"][name] for name in EVENT_TYPES], dtype=np.float32)
                )
                if terminated or truncated:
                    break
            obs = {key: np.stack(frames[key]) for key in ("bev", "seg", "ego")}
            actions = np.asarray(plans[row, : len(frames["bev"])], dtype=np.float32)
            out.append(Branch(t, row, obs, actions, np.stack(frames["events"])))
        return out

    def close(self) -> None:
        self.members.close()


def _without_masks(info: dict[str, Any]) -> dict[str, Any]:
    return {
        key: _without_masks(value) if isinstance(value, dict) else value
        for key, value in info.items()
        if not key.startswith("_")
    }


def _flatten(value: Any, workers: int, group: int) -> Any:
    """Merge the (worker, member) axes of nested vector data; drop the workers' own masks."""
    if isinstance(value, dict):
        flat = {
            key: _flatten(item, workers, group)
            for key, item in value.items()
            if not key.startswith("_") and key != "final_obs"
        }
        if "final_obs" in value:  # per worker, an object array of its members' (or None)
            members = [np.full(group, None, object) if v is None else v for v in value["final_obs"]]
            flat["final_obs"] = np.concatenate(members)
        return flat
    if isinstance(value, np.ndarray) and value.shape[:2] == (workers, group):
        return value.reshape(workers * group, *value.shape[2:])
    return value


@dataclass
class Rollout:
    """Steps ``(T, num_envs, ...)``; ``obs[t]`` is what the policy saw choosing ``actions[t]``."""

    obs: dict[str, np.ndarray]
    actions: np.ndarray
    rewards: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    events: np.ndarray
    """``(T, num_envs, len(EVENT_TYPES))`` events of each step, in ``EVENT_TYPES`` order."""
    final_obs: dict[tuple[int, int], dict[str, np.ndarray]] = field(default_factory=dict)
    """``(t, env) -> observation`` where step ``t`` ended env's episode (the next ``obs[t + 1]``
    of that env is the first of a new episode)."""
    episode_returns: list[float] = field(default_factory=list)
    branches: list[Branch] = field(default_factory=list)

    @property
    def num_steps(self) -> int:
        """Environment steps of the batch (the branches' not included)."""
        return int(self.actions.shape[0] * self.actions.shape[1])

    @property
    def branch_steps(self) -> int:
        return sum(len(branch.actions) for branch in self.branches)


class ParallelCollector:
    """Steps ``num_workers * envs_per_worker`` envs of a scenario; finished episodes reset.

    ``extra_scenarios`` mix other scenarios in (``scenario_per_env``, the first being
    ``env_id``'s). Their observations must have the same spaces. ``overrides`` are config keys
    set in every scenario (e.g. ``expert_in_info``).
    """

    def __init__(
        self,
        env_id: str,
        config: Mapping[str, Any] | None = None,
        num_workers: int | None = None,
        envs_per_worker: int = 2,
        seed: int = 0,
        extra_scenarios: Sequence[Scenario] = (),
        overrides: Mapping[str, Any] | None = None,
    ) -> None:
        self.num_workers = num_workers or default_workers()
        if self.num_workers < 1 or envs_per_worker < 1:
            raise ValueError(
                "num_workers and envs_per_worker must be >= 1, "
                f"got {self.num_workers}, {envs_per_worker}"
            )
        self.envs_per_worker = envs_per_worker
        self.num_envs = self.num_workers * envs_per_worker
        picked = scenario_per_env([(env_id, config or {}), *extra_scenarios], self.num_envs)
        self.scenarios = [name for name, _ in picked]  # the scenario id of every env
        members = [partial(make_env, name, {**cfg, **(overrides or {})}) for name, cfg in picked]
        groups = [
            partial(
                EnvGroup,
                members[w * envs_per_worker : (w + 1) * envs_per_worker],
                first_env=w * envs_per_worker,
            )
            for w in range(self.num_workers)
        ]
        # ``copy=False``: observations are views of shared memory; ``collect`` copies what it keeps.
        # An explicit start method: inside a launcher's worker (joblib's loky) the default one
        # cannot hand the shared-memory buffers to the env processes.
        context = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
        self.envs = AsyncVectorEnv(groups, shared_memory=True, copy=False, context=context)
        obs, info = self.envs.reset(
            seed=[seed + w * envs_per_worker for w in range(self.num_workers)]
        )
        self.obs, self.info = self._flat(obs), self._flat(info)
        self._returns = np.zeros(self.num_envs)

    def _flat(self, value: Any) -> Any:
        return _flatten(value, self.num_workers, self.envs_per_worker)

    def collect(self, policy: Policy, steps: int, progress: bool = False) -> Rollout:
        """Run ``steps`` vector steps (``steps * num_envs`` environment steps)."""
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        obs_log: dict[str, list[np.ndarray]] = {key: [] for key in self.obs}
        actions, rewards, terminated, truncated, events = [], [], [], [], []
        finished: list[float] = []
        final_obs: dict[tuple[int, int], dict[str, np.ndarray]] = {}
        branches: list[Branch] = []
        grouped = (self.num_workers, self.envs_per_worker, 3)
        for t in tqdm(range(steps), desc="collect", disable=not progress, unit="step"):
            action = np.asarray(policy(self.obs, self.info), dtype=np.float32)
            requests = getattr(policy, "branch_requests", None)
            if requests:
                branches.extend(self._branch(t, requests))
            for key, value in self.obs.items():
                obs_log[key].append(value.copy())
            obs, _, _, _, info = self.envs.step(action.reshape(grouped))
            self.obs, self.info = self._flat(obs), self._flat(info)
            reward = self.info["group_reward"]
            term, trunc = self.info["group_terminated"], self.info["group_truncated"]
            events.append(_events_of(self.info, term | trunc))
            self._returns += reward
            for i in np.flatnonzero(term | trunc):
                finished.append(float(self._returns[i]))
                self._returns[i] = 0.0
                final_obs[(t, int(i))] = {
                    k: np.array(v) for k, v in self.info["final_obs"][i].items()
                }
            actions.append(action)
            rewards.append(reward)
            terminated.append(term)
            truncated.append(trunc)
        return Rollout(
            obs={key: np.stack(values) for key, values in obs_log.items()},
            actions=np.stack(actions),
            rewards=np.stack(rewards).astype(np.float32),
            terminated=np.stack(terminated),
            truncated=np.stack(truncated),
            events=np.stack(events),
            final_obs=final_obs,
            episode_returns=finished,
            branches=branches,
        )

    def _branch(self, t: int, requests: Mapping[int, np.ndarray]) -> list[Branch]:
        """Run the requested plans in forks of their envs (every worker at once)."""
        horizon = {len(plan) for plan in requests.values()}
        if len(horizon) != 1:
            raise ValueError(f"branch plans must share one length, got {sorted(horizon)}")
        plans = np.zeros((self.num_envs, horizon.pop(), 3), dtype=np.float32)
        active = np.zeros(self.num_envs, dtype=bool)
        for env, plan in requests.items():
            plans[env], active[env] = plan, True
        return [b for group in self.envs.call("branch", t, plans, active) for b in group]

    def close(self) -> None:
        self.envs.close()

    def __enter__(self) -> ParallelCollector:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _events_of(info: dict[str, Any], done: np.ndarray) -> np.ndarray:
    """Per-env event vector of the step; finished envs report theirs in ``final_info``."""
    final = info.get("final_info", {}).get("events", {})
    out = np.zeros((len(done), len(EVENT_TYPES)), dtype=np.float32)
    for j, name in enumerate(EVENT_TYPES):
        current = np.asarray(info["events"][name], dtype=np.float32)
        out[:, j] = np.where(done, np.asarray(final.get(name, current), dtype=np.float32), current)
    return out
