"""RaWMPC's second training stage: self-evaluation distillation of the cVAE proposer from the
frozen world model (paper Sec. 3.3). Its artifacts: ``labels.pt`` (the labelled states), then
``proposer.ckpt``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L
from omegaconf import DictConfig

from rawmpc_lit import env_configs
from rawmpc_lit.lit.proposer_data import ProposerDataModule
from rawmpc_lit.lit.proposer_module import ProposerModule
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.planning.checked import path_checks
from rawmpc_lit.stages import make_logger, stage


@stage(
    "proposer",
    "trainer",
    "planner.horizon",
    "planner.event_weights",
    "planner.map_check",
    "planner.vehicle_check",
    "seed",
)
def proposer_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Self-evaluation distillation of the cVAE proposer from the frozen world model (Sec. 3.3):
    ``proposer.states`` buffer states labelled once, then ``proposer.steps`` optimisation steps
    over them. The labels rank the candidates by the cost the agent plans with
    (``planner.map_check`` and ``planner.vehicle_check`` included)."""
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
