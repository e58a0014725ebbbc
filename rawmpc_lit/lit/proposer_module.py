"""``ProposerModule``: self-evaluation distillation of the proposer (paper Sec. 3.3).

For every state of a batch (the last frame of a history window from the replay buffer),
``num_samples`` smooth candidates are scored by the frozen world model; the cheapest is the
positive ``A+`` and the ``negatives`` costliest are the negatives (pseudo-labels, no expert).
Supervision (Table 6): ``pos_neg`` (ours), ``positive_only`` (no contrastive term), ``expert``
(the IDM/MOBIL driver's executed actions in the warm-up clips are the positives).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import lightning as L
import numpy as np
import torch

from rawmpc_lit.models.proposer import ActionProposer, proposer_losses
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.candidates import CandidateSampler
from rawmpc_lit.planning.cost import risk_aware_cost
from rawmpc_lit.planning.predictors import History, LearnedPredictor

SUPERVISIONS = ("pos_neg", "positive_only", "expert")


class ProposerModule(L.LightningModule):
    def __init__(
        self,
        world_model: WorldModel,
        weights: Mapping[str, float],
        horizon: int,
        supervision: str = "pos_neg",
        latent: int = 32,
        num_samples: int = 50,
        negatives: int = 5,
        beta_max: float = 0.1,
        contrastive_weight: float = 0.1,
        tau: float = 0.3,
        lr: float = 1e-3,
        max_steps: int = 1000,
        seed: int = 0,
    ) -> None:
        super().__init__()
        if supervision not in SUPERVISIONS:
            raise ValueError(f"unknown supervision {supervision!r}; choose one of {SUPERVISIONS}")
        self.save_hyperparameters(ignore=["world_model", "weights"])
        self.world_model = world_model.requires_grad_(False).eval()
        self.weights = dict(weights)
        self.proposer = ActionProposer(world_model.cfg, horizon, latent)
        self.sampler = CandidateSampler()
        self.rng = np.random.default_rng(seed)

    def pseudo_labels(self, history: History) -> tuple[torch.Tensor, torch.Tensor]:
        """``A+`` ``(B, H, 3)`` and the negatives ``(B, K, H, 3)`` ranked by the frozen model."""
        hp = self.hparams
        batch = history.ego.shape[0]
        candidates = torch.from_numpy(
            np.stack(
                [self.sampler.sample(hp.num_samples, hp.horizon, self.rng) for _ in range(batch)]
            )
        ).to(history.ego.device)
        predictor = LearnedPredictor(self.world_model)
        prediction = predictor.predict_candidates(history, candidates)
        costs = risk_aware_cost(
            predictor.goal(history), prediction.displacement, prediction.events, self.weights
        ).total
        order = torch.argsort(costs, dim=1)
        rows = torch.arange(batch, device=costs.device)[:, None]
        return candidates[rows[:, 0], order[:, 0]], candidates[rows, order[:, -hp.negatives :]]

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        hp = self.hparams
        h = self.world_model.cfg.history
        bev, ego = batch["bev"][:, h - 1], batch["ego"][:, h - 1]
        if hp.supervision == "expert":
            positive, negatives = batch["actions"][:, h - 1 : h - 1 + hp.horizon], None
        else:
            history = History(
                batch["bev"][:, :h], batch["ego"][:, :h], batch["actions"][:, : h - 1]
            )
            positive, negatives = self.pseudo_labels(history)
            positive, negatives = positive.clone(), negatives.clone()  # out of inference mode
            if hp.supervision == "positive_only":
                negatives = None
        beta = hp.beta_max * min(1.0, self.global_step / max(hp.max_steps, 1))  # 0 -> beta_max
        losses = proposer_losses(
            self.proposer, bev, ego, positive, negatives, beta, hp.contrastive_weight, hp.tau
        )
        for name, value in losses.items():
            self.log(f"proposer/{name}", value, batch_size=bev.shape[0], prog_bar=name == "total")
        self.log("proposer/beta", beta)
        return losses["total"]

    def configure_optimizers(self) -> Any:
        return torch.optim.Adam(self.proposer.parameters(), lr=self.hparams.lr)
