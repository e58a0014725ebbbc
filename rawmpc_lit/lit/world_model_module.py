"""``WorldModelModule``: trains the world model on windows of interaction (paper Eq. 7-9)."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from typing import Any

import lightning as L
import torch
from torchmetrics.classification import (
    MulticlassJaccardIndex,
    MultilabelAUROC,
    MultilabelPrecision,
    MultilabelRecall,
)

from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.models import WorldModel, WorldModelConfig, world_model_losses
from rawmpc_lit.models.world_model import balanced_event_weights, ego_frame_targets

LEGACY_MODEL_SWITCHES = {
    "residual_dynamics": False,
    "decode_observed": False,
    "seg_class_balance": False,
    "steer_scale": 1.0,
    "ego_target_scales": (30.0, 50.0, 10.0, 1.0),
}
"""What a checkpoint saved before these world-model switches and units existed was trained
with."""


class WorldModelModule(L.LightningModule):
    """Batches are windows: ``history`` observed steps then ``H`` future steps with the executed
    actions, and the mask of the future steps that belong to the window's episode (see
    ``world_model_losses``). Logs every loss term and the ego position error [m] in training; on
    validation or test windows (``trainer.validate`` / ``trainer.test``, or the training stage's
    held-out episodes, ``train.val_share``) also segmentation mIoU and event recall / precision /
    AUROC, each averaged over the event types that occur in those windows (a type without
    positives has no recall or AUROC to average in). A trained run's event quality is also scored
    on held-out risky episodes by the benchmark (``eval.events``).
    Adam, learning rate decayed cosine-wise from ``lr`` to ``lr_min`` over ``max_steps``.

    With ``event_balance``, L_event's positive steps of each event type are weighted by its
    negatives over its positives among the valid future steps of every training batch so far
    (``balanced_event_weights``, at most ``max_event_pos_weight``); without, L_event is the
    paper's plain BCE. The counts cover the predicted steps only, also where ``decode_observed``
    adds the observed one to the loss. Validation and test losses are always the plain BCE,
    comparable across runs with the same model switches (``decode_observed`` and
    ``seg_class_balance`` change what the event, ego and segmentation losses cover). The counts
    (integers, untouched by precision casts) are part of the checkpoint, so a resumed run goes on
    with them; a checkpoint from before they existed loads with none counted. Under several
    devices each counts its own batches. A checkpoint from before the model switches of
    ``LEGACY_MODEL_SWITCHES`` loads with them as they were.
    """

    def __init__(
        self,
        model: Mapping[str, Any] | WorldModelConfig,
        lr: float = 1e-4,
        lr_min: float = 1e-5,
        max_steps: int = 10_000,
        event_balance: bool = False,
        max_event_pos_weight: float = 100.0,
    ) -> None:
        super().__init__()
        cfg = model if isinstance(model, WorldModelConfig) else WorldModelConfig(**model)
        if max_event_pos_weight < 1:
            raise ValueError(f"max_event_pos_weight must be >= 1, got {max_event_pos_weight}")
        self.save_hyperparameters(
            {
                "model": dict(vars(cfg)),
                "lr": lr,
                "lr_min": lr_min,
                "max_steps": max_steps,
                "event_balance": event_balance,
                "max_event_pos_weight": max_event_pos_weight,
            }
        )
        self.model = WorldModel(cfg)
        n_events = len(EVENT_TYPES)
        self.register_buffer("event_positives", torch.zeros(n_events, dtype=torch.long))
        self.register_buffer("event_steps", torch.zeros((), dtype=torch.long))
        self.metrics = torch.nn.ModuleDict(
            {
                "miou": MulticlassJaccardIndex(num_classes=cfg.num_classes),
                "event_recall": MultilabelRecall(num_labels=n_events, average="none"),
                "event_precision": MultilabelPrecision(num_labels=n_events, average="none"),
                "event_auroc": MultilabelAUROC(num_labels=n_events, average="none"),
            }
        )
        self._scored_positives = torch.zeros(n_events, dtype=torch.long)

    def on_load_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        state = checkpoint["state_dict"]
        for name in ("event_positives", "event_steps"):
            state.setdefault(name, torch.zeros_like(getattr(self, name)))
        saved = checkpoint.get("hyper_parameters", {}).get("model", {})
        legacy = {k: v for k, v in LEGACY_MODEL_SWITCHES.items() if k not in saved}
        if legacy:
            old = self.model.cfg
            cfg = dataclasses.replace(old, **legacy)
            for module in self.model.modules():
                if getattr(module, "cfg", None) is old:
                    module.cfg = cfg
            self.hparams["model"] = dict(vars(cfg))

    def event_pos_weight(self) -> torch.Tensor | None:
        """L_event's weight of each event type's positive steps (``None``: plain BCE)."""
        if not self.hparams.event_balance:
            return None
        return balanced_event_weights(
            self.event_positives.float(),
            self.event_steps.float(),
            self.hparams.max_event_pos_weight,
        )

    def calibrate_events(self, calibrated: bool) -> WorldModel:
        """The world model, its ``predict`` reading events as per-step probabilities again if
        ``calibrated`` (ours; ``planner.calibrated_events``), else as decoded.

        A BCE whose positives weigh ``w`` is minimised by ``logit = log(w p / (1 - p))``, so
        the balanced head (``event_balance``) overstates a rare event's odds ``w``-fold. Under
        ``calibrated`` its logits are shifted by ``-log w`` (``event_pos_weight``, from the counts
        so far), which undoes that; a plain-BCE head is left as it is.
        """
        weight = self.event_pos_weight() if calibrated else None
        shift = torch.zeros_like(self.model.event_logit_shift) if weight is None else -weight.log()
        self.model.event_logit_shift.copy_(shift)
        return self.model

    def _count_events(self, batch: dict[str, torch.Tensor], valid: torch.Tensor) -> None:
        """Add the batch's valid future steps, and those with each event, to the counts."""
        h = self.model.cfg.history
        events = batch["events"][:, h:].reshape(-1, len(EVENT_TYPES))[valid]
        self.event_positives += (events > 0.5).sum(0)
        self.event_steps += valid.sum()

    def _step(self, batch: dict[str, torch.Tensor], stage: str) -> torch.Tensor:
        h = self.model.cfg.history
        mask = batch.get("mask")
        valid = (
            torch.ones(batch["bev"].shape[:2], dtype=torch.bool, device=batch["bev"].device)[:, h:]
            if mask is None
            else mask[:, h:].bool()
        ).flatten()
        pos_weight = None
        size = batch["bev"].shape[0]
        if stage == "train":
            self._count_events(batch, valid)
            pos_weight = self.event_pos_weight()
        if pos_weight is not None:
            names = (f"train/event_pos_weight_{name}" for name in EVENT_TYPES)
            self.log_dict(dict(zip(names, pos_weight, strict=True)), batch_size=size)
        losses, decoded = world_model_losses(self.model, batch, pos_weight)
        for name, value in losses.items():
            self.log(f"{stage}/loss_{name}", value, batch_size=size, prog_bar=name == "total")
        with torch.no_grad():
            scales = decoded.ego.new_tensor(self.model.cfg.ego_target_scales)
            truth = ego_frame_targets(batch["ego"][:, h - 1], batch["ego"][:, h:])
            error = torch.linalg.vector_norm((decoded.ego * scales - truth)[..., 1:3], dim=-1)
            error = error.flatten()[valid].mean()
            self.log(f"{stage}/ego_position_error_m", error, batch_size=size)
            if stage != "train":
                self._update_metrics(batch, decoded, h, valid)
        return losses["total"]

    def _update_metrics(self, batch, decoded, h: int, valid: torch.Tensor) -> None:
        """Metrics over the future steps ``valid`` (flattened ``(B * H,)``) marks."""
        events = batch["events"][:, h:].reshape(-1, len(EVENT_TYPES))[valid].long()
        probs = torch.sigmoid(decoded.event_logits).reshape(-1, len(EVENT_TYPES))[valid]
        for name in ("event_recall", "event_precision", "event_auroc"):
            self.metrics[name].update(probs, events)
        self._scored_positives += events.sum(0).cpu()
        if decoded.seg_logits is not None:
            pred = decoded.seg_logits.flatten(0, 1)[valid].argmax(1)
            self.metrics["miou"].update(pred, batch["seg"][:, h:].flatten(0, 1)[valid].long())

    def _log_metrics(self, stage: str) -> None:
        occurring = self._scored_positives > 0
        for name, metric in self.metrics.items():
            if metric.update_count:
                value = metric.compute()
                if name.startswith("event_"):  # per event type: those that occur, averaged
                    value = value[occurring.to(value.device)].mean() if occurring.any() else None
                if value is not None:
                    self.log(f"{stage}/{name}", value)
                metric.reset()
        self._scored_positives.zero_()

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        return self._step(batch, "train")

    def on_train_batch_end(self, outputs: Any, batch: Any, batch_idx: int) -> None:
        self.model.update_target()

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._step(batch, "val")

    def on_validation_epoch_end(self) -> None:
        self._log_metrics("val")

    def test_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        self._step(batch, "test")

    def on_test_epoch_end(self) -> None:
        self._log_metrics("test")

    def configure_optimizers(self):
        optimizer = torch.optim.Adam(
            (p for p in self.model.parameters() if p.requires_grad), lr=self.hparams.lr
        )
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
            optimizer, T_max=self.hparams.max_steps, eta_min=self.hparams.lr_min
        )
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": schedule, "interval": "step"}}
