"""The benchmark's work list and its execution over worker processes.

Three kinds of task, each filed in the results store under (scenario, route seed) once done:

- ``route``: drive a held-out route closed loop (``routes``) -> RC, DS, success, efficiency,
  comfortness, infractions; its trajectory is saved too;
- ``pdms``: a 4 s non-reactive rollout from a logged state of that route (``pdms``), against the
  oracle planner's progress from the same state (computed once, and filed as the reference);
- ``events``: a held-out risky episode, for agents with a world model (``events``).

A worker builds the agent afresh for every task, seeded by the task, so that a task's result
does not depend on which worker ran it or in what order: a resumed evaluation that runs only
the missing tasks gets the same numbers as an uninterrupted one.
"""

from __future__ import annotations

import json
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any

import hydra
import torch
from omegaconf import DictConfig, OmegaConf

from rawmpc_lit import hashing
from rawmpc_lit.agents.base import Agent
from rawmpc_lit.agents.privileged import OracleAgent
from rawmpc_lit.env import make_env
from rawmpc_lit.env.collector import default_workers
from rawmpc_lit.env_configs import env_node, extra_scenarios
from rawmpc_lit.eval import events, pdms, pool
from rawmpc_lit.eval.routes import drive_route, route_metrics
from rawmpc_lit.eval.store import ResultStore, RouteKey
from rawmpc_lit.fingerprint import code_fingerprint

DONE_METRIC = {"route": "driving_score", "pdms": "pdms", "events": "kept"}
UNHASHED_KEYS = (
    "eval.routes",
    "eval.pdms.routes",
    "eval.events.episodes",
    "eval.workers",
    "train.workers",
    "eval.trajectories",
    "eval.out_dir",
    "results",
    "threads",
    "ablation",
    "report",
)
"""Settings that say how much to evaluate, how fast or where to, never what a task's result is.
A sweep's ``ablation`` node describes its table (rows, labels, metrics); what a row changes is
already in the composed config, and its name in ``run_id`` and ``run_dir``."""
REFERENCE_RUN = "pdms_reference"


@dataclass(frozen=True)
class Task:
    kind: str
    scenario: str
    seed: int
    reference_progress: float | None = None
    """``pdms`` only: the oracle's progress from the same state, if already known."""


def config_hash(cfg: DictConfig, drop: tuple[str, ...] = UNHASHED_KEYS) -> str:
    """The hash an evaluation's results are filed under: its config (see ``UNHASHED_KEYS``), the
    ``conf/env/`` files it names (the evaluated scenarios, as ``scenario_config`` reads them, and
    the training's extra scenarios: the config holds only their names) and the code that computes
    a task's result: this module's (it runs the tasks) and the agent's builder and training stages
    (``code_fingerprint``). How the results are tabled or logged is not part of it."""
    data = OmegaConf.to_container(cfg, resolve=True)
    data["scenario_nodes"] = {name: scenario_config(cfg, name) for name in cfg.eval.scenarios}
    if OmegaConf.select(cfg, "train.extra_scenarios"):
        data["extra_scenario_nodes"] = extra_scenarios(cfg)
    agent = cfg.agent
    return hashing.config_hash(data, drop, code_fingerprint((__name__, agent.build, *agent.stages)))


def scenario_config(cfg: DictConfig, scenario: str) -> dict[str, Any]:
    """The ``conf/env/<scenario>.yaml`` node, in ``eval.weather`` if that is set, seen through
    ``cfg.env``'s sensor (``config.observation``, the BEV raster the agent was trained on): the
    scenarios differ in roads and traffic, not in what the agent observes."""
    return env_node(scenario, cfg.eval.weather, OmegaConf.select(cfg, "env.config.observation"))


ORACLE_PLANNER_KEYS = ("event_weights", "horizon", "num_candidates")
"""The planner settings the PDMS reference's oracle reads: its cost's weights, H and N."""


def oracle_planner(cfg: DictConfig) -> dict[str, Any]:
    """``cfg.planner``'s settings for the PDMS reference's oracle (``ORACLE_PLANNER_KEYS``)."""
    planner = OmegaConf.to_container(cfg.planner, resolve=True)
    return {key: planner[key] for key in ORACLE_PLANNER_KEYS}


def reference_hash(cfg: DictConfig, scenario: str) -> str:
    """What the oracle's PDMS reference from a logged state depends on (of the planner, only
    what the oracle reads: an option of the evaluated agent's planning shares the reference)."""
    return hashing.config_hash(
        {
            "env": scenario_config(cfg, scenario),
            "pdms": {k: v for k, v in cfg.eval.pdms.items() if k != "routes"},
            "planner": oracle_planner(cfg),
            "history": cfg.model.history,
        },
        code=code_fingerprint((pdms.__name__, OracleAgent.__module__)),
    )


def tasks(cfg: DictConfig, store: ResultStore, with_events: bool, key: str) -> list[Task]:
    """The tasks of this evaluation (filed under ``key``, its ``config_hash``) that the store
    does not hold yet."""
    todo: list[Task] = []
    counts = {"route": cfg.eval.routes, "pdms": cfg.eval.pdms.routes}
    counts["events"] = cfg.eval.events.episodes if with_events else 0
    for kind, count in counts.items():
        done = store.done(cfg.run_id, key, DONE_METRIC[kind])
        for scenario in cfg.eval.scenarios:
            references = {}
            if kind == "pdms":
                found = store.frame(
                    run_id=REFERENCE_RUN,
                    config_hash=reference_hash(cfg, scenario),
                    metric="reference_progress_m",
                )
                references = dict(zip(found.route_seed, found.value, strict=True))
            for i in range(count):
                seed = cfg.eval.first_seed + i
                if (scenario, seed) not in done:
                    todo.append(Task(kind, scenario, seed, references.get(seed)))
    return todo


# -- worker side ------------------------------------------------------------------------------
_WORKER: dict[str, Any] = {}


def init_worker(cfg: dict, run_dir: str | None, threads: int | None = None) -> None:
    """Set up this process to run tasks (``threads``: torch threads, in a worker process)."""
    if threads is not None:
        torch.set_num_threads(threads)
    _WORKER.update(cfg=OmegaConf.create(cfg), run_dir=None if run_dir is None else Path(run_dir))


def build_agent(cfg: DictConfig, run_dir: Path | None, seed: int) -> Agent:
    """The evaluated agent, seeded for one task."""
    task_cfg = cfg.copy()
    task_cfg.seed = int(cfg.seed) * 1_000_003 + seed
    return hydra.utils.get_method(cfg.agent.build)(task_cfg, run_dir)


@cache
def _make_env(env_id: str, config_json: str) -> Any:
    return make_env(env_id, json.loads(config_json))


def scenario_env(cfg: DictConfig, scenario: str, agent_config: Mapping, expert: bool) -> Any:
    """The scenario as this evaluation runs it (made once per process and configuration)."""
    node = scenario_config(cfg, scenario)
    config = {**node["config"], **agent_config, "record_frames": True}
    if expert:
        config["expert_in_info"] = True
    return _make_env(node["id"], json.dumps(config, sort_keys=True))


def run_task(task: Task) -> tuple[Task, dict[str, float], dict[str, float] | None]:
    """Run one task in this worker; returns its metrics (and a new PDMS reference, if any)."""
    cfg, run_dir = _WORKER["cfg"], _WORKER["run_dir"]
    agent = build_agent(cfg, run_dir, task.seed)
    if task.kind == "route":
        env = scenario_env(cfg, task.scenario, agent.env_config, expert=False)
        trajectory = drive_route(agent, env, task.seed)
        if cfg.eval.trajectories:
            out = Path(cfg.eval.out_dir) / "trajectories" / f"{task.scenario}_{task.seed}.npz"
            trajectory.save(out)
        return (
            task,
            route_metrics(trajectory, cfg.eval.checkpoint_spacing, cfg.eval.comfort_window),
            None,
        )
    if task.kind == "pdms":
        p = cfg.eval.pdms
        env = scenario_env(cfg, task.scenario, agent.env_config, expert=True)
        state = pdms.log_state(env, task.seed, p.start, cfg.model.history, p.steps)
        if state is None:  # the logged route ended before the window: nothing to score
            return task, {"pdms": float("nan")}, None
        reference, new_reference = task.reference_progress, None
        if reference is None:
            planner = oracle_planner(cfg)
            oracle = OracleAgent(
                planner["event_weights"],
                planner["horizon"],
                planner["num_candidates"],
                p.reference_replan_every,
                seed=task.seed,
            )
            reference = pdms.rollout(oracle, state, p.steps).progress
            new_reference = {"reference_progress_m": reference}
        return task, pdms.pdms_scores(pdms.rollout(agent, state, p.steps), reference), new_reference
    if task.kind == "events":
        env = scenario_env(cfg, task.scenario, {}, expert=False)
        horizon = cfg.planner.horizon
        return task, events.event_episode(agent.world_model, env, task.seed, horizon), None
    raise ValueError(f"unknown task kind {task.kind!r}")


# -- driver side ------------------------------------------------------------------------------
def execute(
    cfg: DictConfig, run_dir: Path | None, todo: list[Task], workers: int | None
) -> Iterator[tuple[Task, dict[str, float], dict[str, float] | None]]:
    """Run ``todo``, in ``workers`` processes (one per core by default), yielding as they end;
    stopped early, the routes running are dropped with the queued ones (``pool.unordered``)."""
    resolved = OmegaConf.to_container(cfg, resolve=True)
    workers = min(workers or default_workers(), max(len(todo), 1))
    args = (resolved, None if run_dir is None else str(run_dir))
    if workers == 1:  # in this process: its torch threads stay as they are
        init_worker(*args)
        yield from map(run_task, todo)
        return
    yield from pool.unordered(run_task, todo, workers, init_worker, (*args, 1))  # 1 torch thread


def file_result(
    cfg: DictConfig,
    store: ResultStore,
    task: Task,
    result: dict[str, float],
    reference: dict[str, float] | None,
    key: str,
) -> None:
    """Store one task's metrics under ``key`` (the evaluation's ``config_hash``), and the PDMS
    reference it computed, atomically."""
    if reference is not None:
        reference_key = RouteKey(
            REFERENCE_RUN, "oracle", reference_hash(cfg, task.scenario), task.scenario, task.seed
        )
        store.add(reference_key, reference)
    store.add(RouteKey(cfg.run_id, cfg.agent.name, key, task.scenario, task.seed), result)
