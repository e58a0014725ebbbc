"""Agents from a finished training run directory."""

from __future__ import annotations

from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from rawmpc_lit import env_configs
from rawmpc_lit.agents.rawmpc import (
    PlanningAgent,
    Proposals,
    joined_proposals,
    proposer_proposals,
    random_proposals,
    stop_proposal,
)
from rawmpc_lit.lit.proposer_module import ProposerModule
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.models.proposer import ActionProposer
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.checked import PathCheck, path_checks
from rawmpc_lit.planning.settings import planner_settings


def _parts(run_dir: Path, overrides: dict) -> tuple[dict, WorldModel, list[PathCheck]]:
    """The run's planner settings (``planning.settings``, with ``overrides``), its trained world
    model and the checks of the predicted paths they ask for (``planning.checked.path_checks``);
    the model's events calibrated as ``calibrated_events`` says
    (``WorldModelModule.calibrate_events``)."""
    cfg = OmegaConf.load(Path(run_dir) / "config.yaml")
    planner = planner_settings(cfg.planner, **overrides)
    module = WorldModelModule.load_from_checkpoint(Path(run_dir) / "world_model.ckpt")
    world_model = module.calibrate_events(planner["calibrated_events"])
    checks = path_checks(planner, env_configs.sensor(cfg), env_configs.step_seconds(cfg))
    return planner, world_model.eval(), checks


def _with_stop(proposals: Proposals, p: dict) -> Proposals:
    """``proposals``, then the stop candidate if ``p["stop_candidate"]`` (ours)."""
    if p["stop_candidate"]:
        return joined_proposals(proposals, stop_proposal(p["horizon"]))
    return proposals


def _agent(
    world_model: WorldModel,
    proposals: Proposals,
    p: dict,
    replan_every: int,
    checks: list[PathCheck],
) -> PlanningAgent:
    """The planning agent over ``proposals`` (``p["num_candidates"]`` of them), after which the
    stop candidate comes with ``stop_candidate`` (ours)."""
    return PlanningAgent(
        world_model,
        _with_stop(proposals, p),
        p["event_weights"],
        p["horizon"],
        p["num_candidates"] + int(p["stop_candidate"]),
        p["action_selection"],
        replan_every,
        checks=checks,
        kinematic_ego=p["kinematic_ego"],
        terminal_events=p["terminal_events"],
    )


def _proposals(proposer_run: Path, world_model: WorldModel, p: dict, seed: int) -> Proposals:
    """``p["num_candidates"]`` proposals of the distilled proposer of ``proposer_run``, drawn at
    ``p["proposal_temperature"]`` (``world_model`` gives the proposer's encoder its sizes)."""
    proposer: ActionProposer = ProposerModule.load_from_checkpoint(
        Path(proposer_run) / "proposer.ckpt", world_model=world_model
    ).proposer
    return proposer_proposals(proposer, p["num_candidates"], seed, p["proposal_temperature"])


def proposal_source(
    proposer_run: Path, world_model: WorldModel, p: dict, seed: int = 0
) -> Proposals:
    """RaWMPC's candidates under the planner settings ``p`` (``planning.settings``) from the
    proposer of ``proposer_run``, which may be another training than ``world_model``'s: its N
    proposals, then the stop candidate with ``stop_candidate``. Beside a run's own proposals, it
    tells whether a world model ranks the proposals of a proposer distilled from another world
    model's judgement as it ranks its own (``eval.selection --proposer-of``; ours)."""
    return _with_stop(_proposals(proposer_run, world_model, p, seed), p)


def rawmpc_agent(run_dir: Path, replan_every: int = 1, seed: int = 0, **planner) -> PlanningAgent:
    """RaWMPC (``agent=rawmpc``): proposer -> world model -> argmin. ``planner`` overrides the
    run's planner config (e.g. ``action_selection=False``). With ``random_candidates`` K > 0
    (ours, not the paper's), K random smooth candidates join the N proposals, after them;
    ``proposal_temperature`` (ours; 1: the paper's) scales the prior's standard deviation the
    proposals are drawn with; ``stop_candidate`` (ours; false: the paper's) adds, last, one
    that brakes to a standstill (``stop_proposal``)."""
    p, world_model, checks = _parts(run_dir, planner)
    proposals = _proposals(run_dir, world_model, p, seed)
    extra = p["random_candidates"]
    if extra < 0:
        raise ValueError(f"random_candidates must be >= 0, got {extra}")
    if extra:
        proposals = joined_proposals(proposals, random_proposals(extra, p["horizon"], seed))
    return _agent(
        world_model,
        proposals,
        {**p, "num_candidates": p["num_candidates"] + extra},
        replan_every,
        checks,
    )


def random_candidate_agent(
    run_dir: Path, replan_every: int = 1, seed: int = 0, **planner
) -> PlanningAgent:
    """The same predictive control over random smooth candidates (no proposer), with the stop
    candidate after them if ``stop_candidate``."""
    p, world_model, checks = _parts(run_dir, planner)
    return _agent(
        world_model,
        random_proposals(p["num_candidates"], p["horizon"], seed),
        p,
        replan_every,
        checks,
    )


def build_rawmpc(cfg: DictConfig, run_dir: Path) -> PlanningAgent:
    """``agent=rawmpc`` from the evaluation config: its planner settings override the run's."""
    planner = OmegaConf.to_container(cfg.planner, resolve=True)
    return rawmpc_agent(run_dir, cfg.agent.replan_every, cfg.seed, **planner)


def build_random_candidates(cfg: DictConfig, run_dir: Path) -> PlanningAgent:
    """RaWMPC's predictive control over random smooth candidates instead of the proposer's (the
    ``quality`` ablation's reference): the same world model, cost and planner settings."""
    planner = OmegaConf.to_container(cfg.planner, resolve=True)
    return random_candidate_agent(run_dir, cfg.agent.replan_every, cfg.seed, **planner)
