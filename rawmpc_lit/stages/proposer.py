"""RaWMPC's second training stage: self-evaluation distillation of the cVAE proposer from the
frozen world model (paper Sec. 3.3). Its artifacts: ``labels.pt`` (the labelled states), then
``proposer.ckpt``."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import lightning as L
from omegaconf import DictConfig, OmegaConf

from rawmpc_lit import env_configs
from rawmpc_lit.env.registry import make_env
from rawmpc_lit.lit.proposer_data import ProposerDataModule
from rawmpc_lit.lit.proposer_module import ProposerModule
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.planning.checked import path_checks
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.stages import make_logger, stage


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


@stage(
    "proposer",
    "trainer",
    "planner.horizon",
    "planner.event_weights",
    "planner.map_check",
    "planner.vehicle_check",
    "planner.kinematic_ego",
    "seed",
)
def proposer_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Self-evaluation distillation of the cVAE proposer from the frozen world model (Sec. 3.3):
    ``proposer.states`` buffer states labelled once, then ``proposer.steps`` optimisation steps
    over them. The labels rank the candidates by the cost the agent plans with
    (``planner.map_check``, ``planner.vehicle_check`` and ``planner.kinematic_ego`` included)."""
    p = cfg.proposer
    world_model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model
    data = ProposerDataModule(
        world_model,
        cfg.planner.event_weights,
        ReplayBuffer.load(run_dir / "buffer.npz"),
        horizon=cfg.planner.horizon,
        states=p.states,
        steps=p.steps,
        batch_size=p.batch_size,
        supervision=p.supervision,
        num_samples=p.num_samples,
        negatives=p.negatives,
        seed=cfg.seed,
        labels_path=run_dir / "labels.pt",
        val_share=p.val_share,
        checks=path_checks(cfg.planner, env_configs.sensor(cfg), env_configs.step_seconds(cfg)),
        positives=p.positives,
        kinematics=collection_kinematics(cfg) if cfg.planner.get("kinematic_ego") else None,
    )
    module = ProposerModule(
        world_model,
        horizon=cfg.planner.horizon,
        latent=p.latent,
        beta_max=p.beta_max,
        contrastive_weight=p.contrastive_weight,
        tau=p.tau,
        lr=p.lr,
        max_steps=p.steps,
        reconstruction=p.reconstruction,
        steer_scale=p.steer_scale,
    )
    trainer = L.Trainer(
        accelerator=cfg.trainer.accelerator,
        devices=cfg.trainer.devices,
        max_steps=p.steps,
        default_root_dir=str(run_dir),
        logger=make_logger(cfg, run_dir, "proposer"),
        enable_checkpointing=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
    )
    trainer.fit(module, datamodule=data)
    trainer.save_checkpoint(run_dir / "proposer.ckpt")
    validation = {
        name.split("/", 1)[1]: float(value)
        for name, value in trainer.callback_metrics.items()
        if name.startswith("proposer/val_")
    }
    return {"states": p.states, "steps": p.steps, **validation}
