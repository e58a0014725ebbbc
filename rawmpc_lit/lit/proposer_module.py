"""``ProposerModule``: self-evaluation distillation of the proposer (paper Sec. 3.3).

Trains the cVAE (Eq. 14) on states the frozen world model has labelled (``ProposerDataModule``):
each batch holds the current frames, their positive ``A+`` (one of each state's positives,
``ProposerDataModule``) and, for the ``pos_neg`` supervision, the negatives. Without negatives
(``positive_only``, ``expert``; Table 6) the contrastive term is dropped. ``beta`` rises
linearly from 0 to ``beta_max`` over ``max_steps``; ``reconstruction`` says how Eq. 14's
reconstruction term sums the sequence (``proposer_losses``) and ``steer_scale`` in which unit it
reads steer (``ActionProposer``).

Validation, on held-out labelled states: ``val_mse``, how far the plan decoded from the prior's
mean is from ``A+`` (the cheapest positive), against ``val_label_variance``, the MSE of the best
constant plan (a proposer that ignores the state scores that); ``val_best_mse``, the MSE of the
closest of ``proposals`` sampled plans to each positive, averaged over the positives (with
several, how well the proposals cover them); ``val_spread``, their standard deviation within a
state (0: the proposals are one plan); ``val_steer_r2``, the share of ``A+``'s steer variance
the prior mean's plan explains (0: no better than the best constant steer; below 0: worse; not
logged where A+'s steer is constant); and ``val_kl``, ``KL(q+ || p^c)`` in nats (near 0: the
latent carries nothing about ``A+``, it has collapsed).
"""

from __future__ import annotations

from typing import Any

import lightning as L
import torch
import torch.nn.functional as F

from rawmpc_lit.models.proposer import (
    ActionProposer,
    check_reconstruction,
    kl_divergence,
    proposer_losses,
)
from rawmpc_lit.models.world_model import WorldModel


class ProposerModule(L.LightningModule):
    def __init__(
        self,
        world_model: WorldModel,
        horizon: int,
        latent: int = 32,
        beta_max: float = 0.1,
        contrastive_weight: float = 0.1,
        tau: float = 0.3,
        lr: float = 1e-3,
        max_steps: int = 1000,
        proposals: int = 10,
        reconstruction: str = "mean",
        steer_scale: float = 1.0,
    ) -> None:
        """``world_model`` gives the sizes of the proposer's state encoder (its config)."""
        super().__init__()
        check_reconstruction(reconstruction)
        self.save_hyperparameters(ignore=["world_model"])
        self.proposer = ActionProposer(world_model.cfg, horizon, latent, steer_scale=steer_scale)

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        hp = self.hparams
        beta = hp.beta_max * min(1.0, self.global_step / max(hp.max_steps, 1))  # 0 -> beta_max
        losses = proposer_losses(
            self.proposer,
            batch["bev"].float(),
            batch["ego"],
            batch["positive"],
            batch.get("negatives"),
            beta,
            hp.contrastive_weight,
            hp.tau,
            hp.reconstruction,
        )
        size = batch["positive"].shape[0]
        for name, value in losses.items():
            self.log(f"proposer/{name}", value, batch_size=size, prog_bar=name == "total")
        self.log("proposer/beta", beta)
        return losses["total"]

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        bev, positives = batch["bev"].float(), batch["positives"]
        positive = positives[:, 0]
        context = self.proposer.condition(bev, batch["ego"])
        prior = self.proposer.conditional_prior(context)
        mean_plan = self.proposer.decode(context, prior.mu)
        generator = torch.Generator(device=bev.device).manual_seed(0)
        plans = self.proposer.propose(bev, batch["ego"], self.hparams.proposals, generator)
        scores = {
            "val_mse": F.mse_loss(mean_plan, positive),
            "val_best_mse": (plans[:, None] - positives[:, :, None])
            .pow(2)
            .mean(dim=(-2, -1))
            .amin(2)
            .mean(),
            "val_label_variance": (positive - positive.mean(dim=0)).pow(2).mean(),
            "val_spread": plans.std(dim=1).mean(),
            "val_kl": kl_divergence(self.proposer.encode(context, positive), prior).mean(),
        }
        steer_variance = (positive[..., 0] - positive[..., 0].mean(dim=0)).pow(2).mean()
        if steer_variance > 0:  # else A+'s steer is one constant, and no share of it is left
            steer_mse = F.mse_loss(mean_plan[..., 0], positive[..., 0])
            scores["val_steer_r2"] = 1 - steer_mse / steer_variance
        for name, value in scores.items():
            self.log(f"proposer/{name}", value, batch_size=positive.shape[0])

    def configure_optimizers(self) -> Any:
        return torch.optim.Adam(self.proposer.parameters(), lr=self.hparams.lr)
