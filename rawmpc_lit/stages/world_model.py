"""RaWMPC's first training stage: warm-up clips, then risk-aware interactive training of the
world model (paper Sec. 3.2). Its artifacts: ``buffer.npz`` and ``checkpoints/`` (a killed stage
resumes from them), then ``world_model.ckpt``."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig, OmegaConf

from rawmpc_lit.agents.interaction import RiskAwareInteraction
from rawmpc_lit.env_configs import extra_scenarios, sensor
from rawmpc_lit.lit.interaction_data import InteractionDataModule, OnlineCollection
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.models import WorldModelConfig
from rawmpc_lit.planning.interaction import EpsilonSchedule, SoftSelection
from rawmpc_lit.stages import make_logger, stage

log = logging.getLogger(__name__)


def data_module(cfg: DictConfig) -> InteractionDataModule:
    env = OmegaConf.to_container(cfg.env, resolve=True)
    t = cfg.train
    return InteractionDataModule(
        env["id"],
        env["config"],
        history=cfg.model.history,
        horizon=cfg.planner.horizon,
        budget=t.budget,
        warmup_ratio=t.warmup_ratio,
        epochs=t.epochs,
        steps_per_epoch=t.steps_per_epoch,
        batch_size=t.batch_size,
        capacity=t.capacity,
        num_envs=t.envs,
        num_workers=t.workers,
        seed=cfg.seed,
        extra_scenarios=extra_scenarios(cfg),
        branch_rate=t.branch_rate,
        val_share=t.val_share,
        val_batches=t.val_batches,
    )


def interaction_policy(cfg: DictConfig, module: WorldModelModule) -> RiskAwareInteraction:
    """The interaction of the epoch to come; the model's events calibrated from the counts so
    far if ``planner.calibrated_events``."""
    t = cfg.train
    return RiskAwareInteraction(
        module.calibrate_events(cfg.planner.calibrated_events),
        cfg.planner.event_weights,
        horizon=cfg.planner.horizon,
        num_samples=t.num_samples,
        sampling=t.sampling,
        schedule=EpsilonSchedule(*t.eps1, *t.eps2),
        selection=SoftSelection(t.k, t.tau_good, t.tau_bad),
        seed=cfg.seed + module.current_epoch,
        branch_probability=t.branch_rate,
        terminal_events=tuple(cfg.planner.terminal_events),
    )


def world_model_module(cfg: DictConfig) -> WorldModelModule:
    """A fresh ``WorldModelModule`` of ``cfg.model``, reading ``cfg.env``'s BEV channels, with
    ``cfg.train``'s optimisation and event loss."""
    t = cfg.train
    model = OmegaConf.to_container(cfg.model, resolve=True)
    channels = len(sensor(cfg).channels)
    if model.setdefault("bev_channels", channels) != channels:
        raise ValueError(
            f"model.bev_channels={model['bev_channels']} disagrees with the env's raster, which "
            f"has {channels} channels (env.config.observation)"
        )
    model_cfg = WorldModelConfig(**model)
    return WorldModelModule(
        vars(model_cfg),
        lr=t.lr,
        lr_min=t.lr_min,
        max_steps=t.epochs * t.steps_per_epoch,
        event_balance=t.event_balance,
        max_event_pos_weight=t.max_event_pos_weight,
    )


def train_world_model(
    cfg: DictConfig, run_dir: Path, data: InteractionDataModule
) -> dict[str, Any]:
    buffer_path, last = run_dir / "buffer.npz", run_dir / "checkpoints" / "last.ckpt"
    resume = last.exists() and buffer_path.exists()
    if resume:
        log.info("resuming from %s", last)
        data.load_buffer(buffer_path)
    else:
        data.warm_up()
        data.save_buffer(buffer_path)
    module = world_model_module(cfg)
    collection = OnlineCollection(lambda m: interaction_policy(cfg, m), buffer_path)
    trainer = L.Trainer(
        **OmegaConf.to_container(cfg.trainer, resolve=True),
        max_epochs=cfg.train.epochs,
        limit_train_batches=cfg.train.steps_per_epoch,
        limit_val_batches=cfg.train.val_batches if cfg.train.val_share > 0 else 0,
        default_root_dir=str(run_dir),
        logger=make_logger(cfg, run_dir, "world_model"),
        callbacks=[collection, ModelCheckpoint(dirpath=run_dir / "checkpoints", save_last=True)],
        num_sanity_val_steps=0,
        enable_model_summary=False,
    )
    trainer.fit(module, datamodule=data, ckpt_path=str(last) if resume else None)
    trainer.save_checkpoint(run_dir / "world_model.ckpt")
    return {"collected": data.collected, "modes": collection.modes}


@stage(
    "env",
    "model",
    "train",
    "trainer",
    "planner.horizon",
    "planner.event_weights",
    "planner.terminal_events",
    "planner.calibrated_events",
    "seed",
)
def world_model_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Warm-up clips, then risk-aware interactive training of the world model (Sec. 3.2)."""
    return train_world_model(cfg, run_dir, data_module(cfg))
