"""RaWMPC's distillation stage: the cVAE proposer fitted to the labelling stage's pseudo-labels
(paper Sec. 3.3; ``rawmpc_lit.stages.labels``, whose ``labels.pt`` it reads). Its artifact:
``proposer.ckpt``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import lightning as L
import torch
from omegaconf import DictConfig

from rawmpc_lit.lit.proposer_data import ProposerDataModule
from rawmpc_lit.lit.proposer_module import ProposerModule
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.stages import make_logger, stage


@stage("proposer", "trainer.accelerator", "trainer.devices", "planner.horizon", "seed")
def proposer_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Self-evaluation distillation of the cVAE proposer from the frozen world model (Sec. 3.3):
    ``proposer.steps`` optimisation steps over the labelled states (Eq. 14), the
    ``proposer.positives`` cheapest of each state's ranked candidates its positives and, for
    ``pos_neg``, the ``proposer.negatives`` costliest its negatives."""
    p = cfg.proposer
    world_model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model
    data = ProposerDataModule(
        torch.load(run_dir / "labels.pt", weights_only=True),
        ReplayBuffer.load(run_dir / "buffer.npz"),
        steps=p.steps,
        batch_size=p.batch_size,
        supervision=p.supervision,
        positives=p.positives,
        negatives=p.negatives,
        seed=cfg.seed,
        val_share=p.val_share,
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
