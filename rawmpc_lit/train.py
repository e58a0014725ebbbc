"""``python -m rawmpc_lit.train agent=<name>``: the agent's training stages, in order.

An agent config (``conf/agent/``) lists its ``stages``: functions ``stage(cfg, run_dir) -> dict``
run one after another; a finished stage is recorded in ``summary.json`` (with its statistics
and time) and not run again. RaWMPC's stages are warm-up -> interactive world-model training
(``world_model_stage``) and self-evaluation distillation (``proposer_stage``).

Writes into ``run_dir``: the resolved ``config.yaml``; ``checkpoints/`` (the world model's last
epoch) and ``buffer.npz`` (the replay buffer at that epoch), from which a killed run resumes;
``world_model.ckpt`` and ``proposer.ckpt``; the logger's training curves; ``summary.json``.
"""

from __future__ import annotations

import json
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hydra
import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader

from rawmpc_lit.agents.interaction import RiskAwareInteraction
from rawmpc_lit.lit.interaction_data import InteractionDataModule, OnlineCollection, WindowStream
from rawmpc_lit.lit.proposer_module import ProposerModule
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.models import WorldModelConfig
from rawmpc_lit.paths import CONFIG_DIR
from rawmpc_lit.planning.interaction import EpsilonSchedule, SoftSelection

log = logging.getLogger(__name__)


def data_module(cfg: DictConfig, model_cfg: WorldModelConfig) -> InteractionDataModule:
    env = OmegaConf.to_container(cfg.env, resolve=True)
    t = cfg.train
    return InteractionDataModule(
        env["id"],
        env["config"],
        history=model_cfg.history,
        horizon=cfg.planner.horizon,
        budget=t.budget,
        warmup_ratio=t.warmup_ratio,
        epochs=t.epochs,
        steps_per_epoch=t.steps_per_epoch,
        batch_size=t.batch_size,
        capacity=t.capacity,
        num_workers=t.workers,
        seed=cfg.seed,
    )


def interaction_policy(cfg: DictConfig, module: WorldModelModule) -> RiskAwareInteraction:
    t = cfg.train
    return RiskAwareInteraction(
        module.model,
        cfg.planner.event_weights,
        horizon=cfg.planner.horizon,
        num_samples=t.num_samples,
        sampling=t.sampling,
        schedule=EpsilonSchedule(*t.eps1, *t.eps2),
        selection=SoftSelection(t.k, t.tau_good, t.tau_bad),
        seed=cfg.seed + module.current_epoch,
    )


def make_logger(cfg: DictConfig, run_dir: Path, name: str):
    return hydra.utils.instantiate(cfg.logger, save_dir=str(run_dir), version=name)


def train_world_model(
    cfg: DictConfig, run_dir: Path, data: InteractionDataModule
) -> dict[str, Any]:
    t = cfg.train
    model_cfg = WorldModelConfig(**OmegaConf.to_container(cfg.model, resolve=True))
    buffer_path, last = run_dir / "buffer.npz", run_dir / "checkpoints" / "last.ckpt"
    resume = last.exists() and buffer_path.exists()
    if resume:
        log.info("resuming from %s", last)
        data.load_buffer(buffer_path)
    else:
        data.warm_up()
        data.save_buffer(buffer_path)
    module = WorldModelModule(
        vars(model_cfg), lr=t.lr, lr_min=t.lr_min, max_steps=t.epochs * t.steps_per_epoch
    )
    collection = OnlineCollection(lambda m: interaction_policy(cfg, m), buffer_path)
    trainer = L.Trainer(
        **OmegaConf.to_container(cfg.trainer, resolve=True),
        max_epochs=t.epochs,
        limit_train_batches=t.steps_per_epoch,
        default_root_dir=str(run_dir),
        logger=make_logger(cfg, run_dir, "world_model"),
        callbacks=[collection, ModelCheckpoint(dirpath=run_dir / "checkpoints", save_last=True)],
        num_sanity_val_steps=0,
        enable_model_summary=False,
    )
    trainer.fit(module, datamodule=data, ckpt_path=str(last) if resume else None)
    trainer.save_checkpoint(run_dir / "world_model.ckpt")
    return {"collected": data.collected, "modes": collection.modes}


def world_model_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Warm-up clips, then risk-aware interactive training of the world model (Sec. 3.2)."""
    model_cfg = WorldModelConfig(**OmegaConf.to_container(cfg.model, resolve=True))
    return train_world_model(cfg, run_dir, data_module(cfg, model_cfg))


def proposer_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Self-evaluation distillation of the cVAE proposer from the frozen world model (Sec. 3.3)."""
    p = cfg.proposer
    world_model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model
    model_cfg = WorldModelConfig(**OmegaConf.to_container(cfg.model, resolve=True))
    data = data_module(cfg, model_cfg)
    data.load_buffer(run_dir / "buffer.npz")
    module = ProposerModule(
        world_model,
        cfg.planner.event_weights,
        horizon=cfg.planner.horizon,
        supervision=p.supervision,
        latent=p.latent,
        num_samples=p.num_samples,
        negatives=p.negatives,
        beta_max=p.beta_max,
        contrastive_weight=p.contrastive_weight,
        tau=p.tau,
        lr=p.lr,
        max_steps=p.steps,
        seed=cfg.seed,
    )
    h = world_model.cfg.history
    expert = p.supervision == "expert"
    length = h + cfg.planner.horizon if expert else h
    stream = WindowStream(data.buffer, p.batch_size, length, p.steps, cfg.seed, warmup_only=expert)
    trainer = L.Trainer(
        accelerator=cfg.trainer.accelerator,
        devices=cfg.trainer.devices,
        max_steps=p.steps,
        default_root_dir=str(run_dir),
        logger=make_logger(cfg, run_dir, "proposer"),
        enable_checkpointing=False,
        enable_model_summary=False,
    )
    trainer.fit(module, DataLoader(stream, batch_size=None))
    trainer.save_checkpoint(run_dir / "proposer.ckpt")
    return {"steps": p.steps}


Stage = Callable[[DictConfig, Path], dict[str, Any] | None]


def stage_name(path: str) -> str:
    return path.rsplit(".", 1)[-1]


def is_trained(cfg: DictConfig, run_dir: Path) -> bool:
    """Whether every training stage of ``cfg.agent`` has finished in ``run_dir``."""
    summary_path = Path(run_dir) / "summary.json"
    if not summary_path.exists():
        return not cfg.agent.stages
    done = json.loads(summary_path.read_text()).get("stages", {})
    return all(stage_name(path) in done for path in cfg.agent.stages)


def run(cfg: DictConfig) -> Path:
    """Run the agent's unfinished training stages in ``cfg.run_dir``; return the run dir."""
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else {}
    done = summary.setdefault("stages", {})
    for path in cfg.agent.stages:
        name = stage_name(path)
        if name in done:
            continue
        L.seed_everything(cfg.seed, workers=True)
        stage: Stage = hydra.utils.get_method(path)
        start = time.perf_counter()
        log.info("stage %s", name)
        stats = stage(cfg, run_dir) or {}
        done[name] = {**stats, "seconds": time.perf_counter() - start}
        summary_path.write_text(json.dumps(summary, indent=2))
    log.info("run complete: %s", run_dir)
    return run_dir


@hydra.main(config_path=str(CONFIG_DIR), config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    run(cfg)


if __name__ == "__main__":
    main()
