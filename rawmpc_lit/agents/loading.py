"""Agents from a finished training run directory."""

from __future__ import annotations

from pathlib import Path

from omegaconf import OmegaConf

from rawmpc_lit.agents.rawmpc import PlanningAgent, proposer_proposals, random_proposals
from rawmpc_lit.lit.proposer_module import ProposerModule
from rawmpc_lit.lit.world_model_module import WorldModelModule


def _parts(run_dir: Path):
    run_dir = Path(run_dir)
    cfg = OmegaConf.load(run_dir / "config.yaml")
    world_model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model.eval()
    return cfg, world_model


def rawmpc_agent(run_dir: Path, replan_every: int = 1, seed: int = 0, **planner) -> PlanningAgent:
    """RaWMPC (``agent=rawmpc``): proposer -> world model -> argmin. ``planner`` overrides the
    run's planner config (e.g. ``action_selection=False``)."""
    cfg, world_model = _parts(run_dir)
    p = {**OmegaConf.to_container(cfg.planner, resolve=True), **planner}
    proposer = ProposerModule.load_from_checkpoint(
        Path(run_dir) / "proposer.ckpt", world_model=world_model, weights=p["event_weights"]
    ).proposer
    proposals = proposer_proposals(proposer, p["num_candidates"], seed)
    return PlanningAgent(
        world_model,
        proposals,
        p["event_weights"],
        p["horizon"],
        p["num_candidates"],
        p["action_selection"],
        replan_every,
    )


def random_candidate_agent(run_dir: Path, replan_every: int = 1, seed: int = 0) -> PlanningAgent:
    """The same predictive control over random smooth candidates (no proposer)."""
    cfg, world_model = _parts(run_dir)
    p = OmegaConf.to_container(cfg.planner, resolve=True)
    proposals = random_proposals(p["num_candidates"], p["horizon"], seed)
    return PlanningAgent(
        world_model,
        proposals,
        p["event_weights"],
        p["horizon"],
        p["num_candidates"],
        True,
        replan_every,
    )
