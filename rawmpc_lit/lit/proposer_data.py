"""The proposer's training set: replay-buffer states labelled once (paper Sec. 3.3).

Pseudo-labels come from the frozen world model: for each state, ``num_samples`` smooth
candidates are rolled out and scored with the risk-aware cost (Eq. 6); the cheapest is the
positive ``A+`` and the ``negatives`` costliest are the negatives. With ``positives`` K+ > 1
(ours; the paper's is 1) the K+ cheapest are all positives, and each training batch draws one of
them per state, uniformly: a state then has several good manoeuvres for the cVAE's latent to tell
apart, where the single argmin gives it one and the latent collapses. Labelling is what costs (one
world-model rollout per candidate), fitting the cVAE to the labels is cheap, so the states are
labelled once and the proposer then takes as many optimisation steps over them as its budget
allows (``proposer.states`` and ``proposer.steps``). The ``expert`` supervision (Table 6) labels
warm-up windows with the IDM/MOBIL driver's executed actions instead (one positive), with no
negatives.

A share of the labelled states (``val_share``) is held out: the proposer is scored on them
(``ProposerModule.validation_step``), not trained. The labels are written to ``labels.pt`` in the
stage directory, so a killed stage does not label again. They name each state by its slot in the
replay buffer, which the stage keeps beside them, instead of copying its frame.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, IterableDataset
from tqdm.auto import tqdm

from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.candidates import CandidateSampler
from rawmpc_lit.planning.checked import PathCheck, world_model_predictor
from rawmpc_lit.planning.cost import risk_aware_cost
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.planning.predictors import History

SUPERVISIONS = ("pos_neg", "positive_only", "expert")
LABEL_CHUNK = 16
"""States labelled per world-model call."""


def pseudo_labels(
    world_model: WorldModel,
    weights: Mapping[str, float],
    history: History,
    candidates: torch.Tensor,
    negatives: int,
    checks: Sequence[PathCheck] = (),
    positives: int = 1,
    kinematics: EgoKinematics | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """The ``positives`` cheapest ``(B, K+, H, 3)``, cheapest first (``A+`` first), and the
    ``negatives`` costliest ``(B, K, H, 3)`` of ``candidates`` ``(B, N, H, 3)``, ranked by the
    frozen world model's risk-aware cost from ``history``: the same cost the agent plans with,
    its ``checks`` (``planning.checked``) included and, given ``kinematics``, the ego's motion
    from them instead of the model (``planner.kinematic_ego``)."""
    if positives < 1 or negatives < 0 or positives + negatives > candidates.shape[1]:
        raise ValueError(
            f"need positives >= 1, negatives >= 0 and positives + negatives <= num_samples, "
            f"got {positives}, {negatives} and {candidates.shape[1]}"
        )
    predictor = world_model_predictor(world_model, checks, kinematics is not None, kinematics)
    prediction = predictor.predict_candidates(history, candidates)
    costs = risk_aware_cost(
        predictor.goal(history), prediction.displacement, prediction.events, weights
    ).total
    order = torch.argsort(costs, dim=1)
    rows = torch.arange(candidates.shape[0], device=costs.device)[:, None]
    return candidates[rows, order[:, :positives]], candidates[rows, order[:, -negatives:]]


def label_states(
    world_model: WorldModel,
    weights: Mapping[str, float],
    buffer: ReplayBuffer,
    states: int,
    horizon: int,
    supervision: str = "pos_neg",
    num_samples: int = 50,
    negatives: int = 5,
    seed: int = 0,
    progress: bool = True,
    device: torch.device | str = "cpu",
    checks: Sequence[PathCheck] = (),
    positives: int = 1,
    kinematics: EgoKinematics | None = None,
) -> dict[str, torch.Tensor]:
    """``states`` states drawn uniformly from ``buffer`` (every frame, its history padded as the
    agent's is), each with its labels: the ``frame`` ``(S,)``, the buffer slot of its current
    observation, ``positives`` ``(S, K+, H, 3)`` (cheapest first) and, for ``pos_neg``,
    ``negatives`` ``(S, K, H, 3)``, ranked as ``pseudo_labels`` ranks them. ``expert``: windows
    of the warm-up clips, their executed actions (``K+ = 1``). The world model ranks on
    ``device``; the labels are kept on the CPU (``with_frames`` adds the
    observations)."""
    if supervision not in SUPERVISIONS:
        raise ValueError(f"unknown supervision {supervision!r}; choose one of {SUPERVISIONS}")
    if states < 1:
        raise ValueError(f"states must be >= 1, got {states}")
    h = world_model.cfg.history
    world_model = world_model.to(device)
    rng = np.random.default_rng(seed)
    sampler = CandidateSampler()
    parts: dict[str, list[torch.Tensor]] = {"frame": [], "positives": []}
    if supervision == "pos_neg":
        parts["negatives"] = []
    for start in tqdm(range(0, states, LABEL_CHUNK), desc="label", disable=not progress):
        size = min(LABEL_CHUNK, states - start)
        if supervision == "expert":
            window = buffer.sample(size, h + horizon, rng, warmup_only=True)
            positive = window["actions"][:, None, h - 1 : h - 1 + horizon]
        else:
            window = buffer.sample(size, h, rng, padded_history=h)
            history = History(
                window["bev"].to(device),
                window["ego"].to(device),
                window["actions"][:, : h - 1].to(device),
            )
            candidates = np.stack([sampler.sample(num_samples, horizon, rng) for _ in range(size)])
            positive, negative = pseudo_labels(
                world_model,
                weights,
                history,
                torch.from_numpy(candidates).to(device),
                negatives,
                checks,
                positives,
                kinematics,
            )
            positive = positive.cpu()
            if "negatives" in parts:
                parts["negatives"].append(negative.cpu())
        parts["frame"].append(window["slot"][:, h - 1])
        parts["positives"].append(positive)
    return {key: torch.cat(value) for key, value in parts.items()}


def with_frames(
    labels: Mapping[str, torch.Tensor], buffer: ReplayBuffer
) -> dict[str, torch.Tensor]:
    """``label_states``' labels with each state's current observation in place of its ``frame``:
    ``bev`` ``(S, C, H, W)`` (float16, as the buffer stores it) and ``ego`` ``(S, 7)``."""
    frame = labels["frame"].numpy()
    rest = {key: value for key, value in labels.items() if key != "frame"}
    bev, ego = torch.from_numpy(buffer.bev[frame]), torch.from_numpy(buffer.ego[frame])
    return {"bev": bev, "ego": ego, **rest}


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
    """Labels ``states`` buffer states with the frozen world model (or reads ``labels_path``
    if an earlier run wrote it, with the same ``buffer``), then serves ``steps`` batches of
    ``batch_size`` of them (``LabelledBatches``); the last ``val_share`` of the states (at least
    one, and one fewer than all) are the validation batch instead, with all their
    ``positives``."""

    def __init__(
        self,
        world_model: WorldModel,
        weights: Mapping[str, float],
        buffer: ReplayBuffer,
        horizon: int,
        states: int,
        steps: int,
        batch_size: int,
        supervision: str = "pos_neg",
        num_samples: int = 50,
        negatives: int = 5,
        seed: int = 0,
        labels_path: Path | None = None,
        val_share: float = 0.1,
        checks: Sequence[PathCheck] = (),
        positives: int = 1,
        kinematics: EgoKinematics | None = None,
    ) -> None:
        super().__init__()
        if not 0.0 < val_share < 1.0 or states < 2:
            raise ValueError(f"need states >= 2 and 0 < val_share < 1, got {states}, {val_share}")
        self.world_model, self.weights, self.buffer = world_model, dict(weights), buffer
        self.horizon, self.states, self.steps, self.batch_size = horizon, states, steps, batch_size
        self.supervision, self.num_samples, self.negatives = supervision, num_samples, negatives
        self.seed, self.labels_path, self.checks = seed, labels_path, tuple(checks)
        self.positives, self.kinematics = positives, kinematics
        self.validation = min(states - 1, max(1, round(val_share * states)))
        self.labels: dict[str, torch.Tensor] | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.labels is not None:
            return
        path = self.labels_path
        if path is not None and path.exists():
            labels = torch.load(path, weights_only=True)
        else:
            labels = self._label()
            if path is not None:
                partial = path.with_suffix(".partial")
                torch.save(labels, partial)
                partial.replace(path)
        self.labels = with_frames(labels, self.buffer)

    def _label(self) -> dict[str, torch.Tensor]:
        """``label_states`` on the trainer's device (the CPU without a trainer)."""
        device = self.trainer.strategy.root_device if self.trainer is not None else "cpu"
        return label_states(
            self.world_model,
            self.weights,
            self.buffer,
            self.states,
            self.horizon,
            self.supervision,
            self.num_samples,
            self.negatives,
            self.seed,
            device=device,
            checks=self.checks,
            positives=self.positives,
            kinematics=self.kinematics,
        )

    def _split(self, validation: bool) -> dict[str, torch.Tensor]:
        assert self.labels is not None, "setup() labels the states first"
        part = slice(-self.validation, None) if validation else slice(None, -self.validation)
        return {key: value[part] for key, value in self.labels.items()}

    def train_dataloader(self) -> DataLoader:
        stream = LabelledBatches(self._split(False), self.batch_size, self.steps, self.seed)
        return DataLoader(stream, batch_size=None)

    def val_dataloader(self) -> DataLoader:
        return DataLoader([self._split(True)], batch_size=None)
