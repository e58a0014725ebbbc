"""The proposer's training set (paper Sec. 3.3): the labelled states
(``lit.labelling.label_states``) as the cVAE is fitted to them.

Each state's ``A+`` is its cheapest plan and its negatives its ``negatives`` costliest. With
``positives`` K+ > 1 (ours; the paper's is 1) the K+ cheapest are all positives, and each
training batch draws one of them per state, uniformly: a state then has several good manoeuvres
for the cVAE's latent to tell apart, where the single argmin gives it one and the latent
collapses. The proposer takes as many optimisation steps over the states as its budget allows
(``proposer.steps``). A share of the labelled states (``val_share``) is held out: the proposer
is scored on them (``ProposerModule.validation_step``), not trained.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping

import lightning as L
import torch
from torch.utils.data import DataLoader, IterableDataset

from rawmpc_lit.lit.labelling import SUPERVISIONS
from rawmpc_lit.lit.replay import ReplayBuffer


def training_labels(
    labels: Mapping[str, torch.Tensor],
    buffer: ReplayBuffer,
    supervision: str = "pos_neg",
    positives: int = 1,
    negatives: int = 5,
) -> dict[str, torch.Tensor]:
    """What the cVAE is fitted to, from ``label_states``' ``labels`` of ``buffer``: each state's
    current observation, ``bev`` ``(S, C, H, W)`` (float16, as the buffer stores it) and ``ego``
    ``(S, 7)``; its ``positives`` ``(S, K+, H, 3)``, the ``positives`` cheapest plans (``A+``
    first; ``expert``: the one executed plan, whatever ``positives`` says); and, for ``pos_neg``,
    its ``negatives`` ``(S, K, H, 3)``, the ``negatives`` costliest."""
    if supervision not in SUPERVISIONS:
        raise ValueError(f"unknown supervision {supervision!r}; choose one of {SUPERVISIONS}")
    plans = labels["plans"]
    served = negatives if supervision == "pos_neg" else 0
    if supervision == "expert":
        positives = 1
    elif positives < 1 or positives + served > plans.shape[1]:
        raise ValueError(
            f"need positives >= 1 and positives + negatives <= num_samples, got {positives}, "
            f"{served} and {plans.shape[1]}"
        )
    if supervision == "pos_neg" and negatives < 1:
        raise ValueError(
            f"pos_neg needs negatives >= 1 (positive_only is the supervision without them), "
            f"got {negatives}"
        )
    frame = labels["frame"].numpy()
    out = {
        "bev": torch.from_numpy(buffer.bev[frame]),
        "ego": torch.from_numpy(buffer.ego[frame]),
        "positives": plans[:, :positives],
    }
    if served:
        out["negatives"] = plans[:, plans.shape[1] - served :]
    return out


class LabelledBatches(IterableDataset):
    """``steps`` batches of labelled states, drawn uniformly with replacement; each state's
    ``positive`` ``(B, H, 3)`` is one of its ``positives``, drawn uniformly (with one positive
    a state, that one)."""

    def __init__(self, labels: Mapping[str, torch.Tensor], batch: int, steps: int, seed: int):
        self.labels, self.batch, self.steps = labels, batch, steps
        self.generator = torch.Generator().manual_seed(seed)

    def __len__(self) -> int:
        return self.steps

    def __iter__(self) -> Iterator[dict[str, torch.Tensor]]:
        size, count = self.labels["positives"].shape[:2]
        for _ in range(self.steps):
            index = torch.randint(size, (self.batch,), generator=self.generator)
            batch = {key: value[index] for key, value in self.labels.items()}
            positives = batch.pop("positives")
            choice = (  # one positive a state: no draw, the states' draws alone make the batch
                torch.randint(count, (self.batch,), generator=self.generator)
                if count > 1
                else torch.zeros(self.batch, dtype=torch.long)
            )
            yield {**batch, "positive": positives[torch.arange(self.batch), choice]}


class ProposerDataModule(L.LightningDataModule):
    """``steps`` batches of ``batch_size`` of the labelled states (``training_labels`` of
    ``label_states``' ``labels``, served by ``LabelledBatches``); the last ``val_share`` of the
    states (at least one, and one fewer than all) are the validation batch instead, with all
    their ``positives``."""

    def __init__(
        self,
        labels: Mapping[str, torch.Tensor],
        buffer: ReplayBuffer,
        steps: int,
        batch_size: int,
        supervision: str = "pos_neg",
        positives: int = 1,
        negatives: int = 5,
        seed: int = 0,
        val_share: float = 0.1,
    ) -> None:
        super().__init__()
        states = len(labels["frame"])
        if not 0.0 < val_share < 1.0 or states < 2:
            raise ValueError(f"need states >= 2 and 0 < val_share < 1, got {states}, {val_share}")
        self.labels = training_labels(labels, buffer, supervision, positives, negatives)
        self.steps, self.batch_size, self.seed = steps, batch_size, seed
        self.validation = min(states - 1, max(1, round(val_share * states)))

    def _split(self, validation: bool) -> dict[str, torch.Tensor]:
        part = slice(-self.validation, None) if validation else slice(None, -self.validation)
        return {key: value[part] for key, value in self.labels.items()}

    def train_dataloader(self) -> DataLoader:
        stream = LabelledBatches(self._split(False), self.batch_size, self.steps, self.seed)
        return DataLoader(stream, batch_size=None)

    def val_dataloader(self) -> DataLoader:
        return DataLoader([self._split(True)], batch_size=None)
