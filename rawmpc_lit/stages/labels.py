"""RaWMPC's labelling stage, between the world model and the distillation (paper Sec. 3.3): the
frozen world model ranks ``proposer.num_samples`` smooth candidates in each of
``proposer.states`` replay-buffer states, once. Its artifact: ``labels.pt``
(``lit.labelling.label_states``); a killed stage goes on from ``labels.partial.pt``.

Its cache key holds only what ranks the candidates, so a proposer trained again with another
loss, latent, K+, number of negatives or step budget reads the same labels instead of labelling
again (``rawmpc_lit.stages.proposer``)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig, OmegaConf

from rawmpc_lit import env_configs
from rawmpc_lit.env.registry import make_env
from rawmpc_lit.lit.labelling import label_states, save_whole
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.planning.checked import path_checks
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.stages import stage


def collection_kinematics(cfg: DictConfig) -> EgoKinematics:
    """The ego kinematics the buffer was collected with: those of ``env`` and of every
    ``train.extra_scenarios``, in each weather of their mix. The buffer does not say which
    scenario or weather a frame comes from, so labels ranked with the ego's known motion
    (``planner.kinematic_ego``) need them to be one; a ``ValueError`` names them otherwise."""
    env = OmegaConf.to_container(cfg.env, resolve=True)
    found: dict[EgoKinematics, str] = {}
    for env_id, config in [(env["id"], env["config"]), *env_configs.extra_scenarios(cfg)]:
        scenario = make_env(env_id, config)
        scenario.reset(seed=int(cfg.seed))
        kinematics = EgoKinematics.of(scenario)
        for weather in scenario.unwrapped.weathers:
            found.setdefault(replace(kinematics, friction=weather.friction), env_id)
        scenario.close()
    if len(found) > 1:
        raise ValueError(
            "planner.kinematic_ego labels the proposer's states with one ego kinematics, but the "
            f"buffer was collected with several: {list(found.items())} (one friction, one set of "
            "actuator limits across env, train.extra_scenarios and their weathers)"
        )
    return next(iter(found))


def trainer_device(cfg: DictConfig) -> torch.device:
    """The device a Lightning trainer of ``cfg.trainer`` computes on."""
    trainer = L.Trainer(
        accelerator=cfg.trainer.accelerator,
        devices=cfg.trainer.devices,
        logger=False,
        enable_checkpointing=False,
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    return trainer.strategy.root_device


@stage(
    "trainer.accelerator",
    "trainer.devices",
    "planner.horizon",
    "planner.event_weights",
    "planner.terminal_events",
    "planner.calibrated_events",
    "planner.map_check",
    "planner.vehicle_check",
    "planner.vehicle_check_braking",
    "planner.check_clearance",
    "planner.kinematic_ego",
    "proposer.supervision",
    "proposer.states",
    "proposer.num_samples",
    "seed",
)
def labels_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """The proposer's pseudo-labels (Sec. 3.3): ``proposer.states`` buffer states, each with
    ``proposer.num_samples`` candidates ranked by the cost the agent plans with
    (``planner.map_check``, ``planner.vehicle_check``, ``planner.check_clearance``,
    ``planner.kinematic_ego``, ``planner.terminal_events`` and ``planner.calibrated_events``
    included);
    ``expert``: warm-up windows and the driver's executed actions."""
    p, partial = cfg.proposer, run_dir / "labels.partial.pt"
    labels = label_states(
        WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").calibrate_events(
            cfg.planner.calibrated_events
        ),
        cfg.planner.event_weights,
        ReplayBuffer.load(run_dir / "buffer.npz"),
        p.states,
        cfg.planner.horizon,
        p.supervision,
        p.num_samples,
        seed=cfg.seed,
        device=trainer_device(cfg),
        checks=path_checks(cfg.planner, env_configs.sensor(cfg), env_configs.step_seconds(cfg)),
        kinematics=collection_kinematics(cfg) if cfg.planner.kinematic_ego else None,
        partial=partial,
        terminal_events=tuple(cfg.planner.terminal_events),
    )
    save_whole(labels, run_dir / "labels.pt")
    partial.unlink(missing_ok=True)
    stats: dict[str, Any] = {"states": len(labels["frame"]), "plans": labels["plans"].shape[1]}
    if "costs" in labels:  # how far apart the cheapest, the median and the costliest candidate are
        for name, q in (("best", 0.0), ("median", 0.5), ("worst", 1.0)):
            stats[f"mean_{name}_cost"] = float(labels["costs"].quantile(q, dim=1).mean())
    return stats
