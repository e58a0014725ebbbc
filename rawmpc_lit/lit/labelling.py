"""The proposer's pseudo-labels (paper Sec. 3.3): replay-buffer states, each with smooth
candidates ranked by the frozen world model's risk-aware cost (Eq. 6), once.

For each state, ``num_samples`` candidates are rolled out and scored, and kept as its ``plans``,
cheapest first, with their ``costs``: the cheapest is ``A+``, the costliest are the negatives
(``lit.proposer_data.training_labels`` picks them). Labelling is what costs (one world-model
rollout per candidate), fitting the cVAE to the labels is cheap, so the states are labelled once,
in a stage of their own (``rawmpc_lit.stages.labels``), and the whole ranking is kept: K+, the
negatives and all the fit reads can change without labelling again. The ``expert`` supervision
(Table 6) labels warm-up windows with the IDM/MOBIL driver's executed actions instead, one plan
a state. The labels name each state by its slot in the replay buffer instead of copying its
frame.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import torch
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
SAVE_EVERY = 8
"""Chunks labelled between two saves of a labelling's progress (``label_states``' ``partial``)."""


def ranked_candidates(
    world_model: WorldModel,
    weights: Mapping[str, float],
    history: History,
    candidates: torch.Tensor,
    checks: Sequence[PathCheck] = (),
    kinematics: EgoKinematics | None = None,
    terminal_events: Sequence[str] = (),
) -> tuple[torch.Tensor, torch.Tensor]:
    """``candidates`` ``(B, N, H, 3)`` ordered by the frozen world model's risk-aware cost (Eq. 6)
    from ``history``, cheapest first, and those costs ``(B, N)``: the cost the agent plans with,
    its ``checks`` (``planning.checked``) and ``terminal_events`` included and, given
    ``kinematics``, the ego's motion from them instead of the model (``planner.kinematic_ego``)."""
    predictor = world_model_predictor(world_model, checks, kinematics is not None, kinematics)
    prediction = predictor.predict_candidates(history, candidates)
    costs = risk_aware_cost(
        predictor.goal(history),
        prediction.displacement,
        prediction.events,
        weights,
        terminal=terminal_events,
    ).total
    costs, order = torch.sort(costs, dim=1)
    rows = torch.arange(candidates.shape[0], device=costs.device)[:, None]
    return candidates[rows, order], costs


def label_states(
    world_model: WorldModel,
    weights: Mapping[str, float],
    buffer: ReplayBuffer,
    states: int,
    horizon: int,
    supervision: str = "pos_neg",
    num_samples: int = 50,
    seed: int = 0,
    progress: bool = True,
    device: torch.device | str = "cpu",
    checks: Sequence[PathCheck] = (),
    kinematics: EgoKinematics | None = None,
    partial: Path | None = None,
    terminal_events: Sequence[str] = (),
) -> dict[str, torch.Tensor]:
    """``states`` states drawn uniformly from ``buffer`` (every frame, its history padded as the
    agent's is), each with its labels: the ``frame`` ``(S,)``, the buffer slot of its current
    observation; its ``plans`` ``(S, num_samples, H, 3)``, smooth candidates ranked as
    ``ranked_candidates`` ranks them (cheapest first), and their ``costs`` ``(S, num_samples)``.
    ``expert``: windows of the warm-up clips, ``plans`` ``(S, 1, H, 3)`` their executed actions.
    The world model ranks on ``device``; the labels are kept on the CPU.

    Each chunk of ``LABEL_CHUNK`` states draws them and their candidates with a generator of its
    own, seeded by ``(seed, chunk)``. ``partial``, if given, receives the chunks labelled so far
    every ``SAVE_EVERY`` chunks, and a labelling that finds it goes on after them: a killed
    labelling resumed there ends with the labels of one that ran through."""
    if supervision not in SUPERVISIONS:
        raise ValueError(f"unknown supervision {supervision!r}; choose one of {SUPERVISIONS}")
    if states < 1 or num_samples < 1:
        raise ValueError(f"states and num_samples must be >= 1, got {states} and {num_samples}")
    h = world_model.cfg.history
    world_model = world_model.to(device)
    sampler = CandidateSampler()
    chunks: list[dict[str, torch.Tensor]] = (
        torch.load(partial, weights_only=True) if partial is not None and partial.exists() else []
    )
    total = -(-states // LABEL_CHUNK)
    bar = tqdm(total=total, initial=len(chunks), desc="label", unit="chunk", disable=not progress)
    for chunk in range(len(chunks), total):
        size = min(LABEL_CHUNK, states - chunk * LABEL_CHUNK)
        rng = np.random.default_rng((seed, chunk))
        if supervision == "expert":
            window = buffer.sample(size, h + horizon, rng, warmup_only=True)
            labels = {"plans": window["actions"][:, None, h - 1 : h - 1 + horizon]}
        else:
            window = buffer.sample(size, h, rng, padded_history=h)
            history = History(
                window["bev"].to(device),
                window["ego"].to(device),
                window["actions"][:, : h - 1].to(device),
            )
            candidates = np.stack([sampler.sample(num_samples, horizon, rng) for _ in range(size)])
            plans, costs = ranked_candidates(
                world_model,
                weights,
                history,
                torch.from_numpy(candidates).to(device),
                checks,
                kinematics,
                terminal_events,
            )
            labels = {"plans": plans.cpu(), "costs": costs.cpu()}
        chunks.append({"frame": window["slot"][:, h - 1], **labels})
        bar.update()
        if partial is not None and (chunk + 1) % SAVE_EVERY == 0 and chunk + 1 < total:
            save_whole(chunks, partial)
    bar.close()
    return {key: torch.cat([chunk[key] for chunk in chunks]) for key in chunks[0]}


def save_whole(value: object, path: Path) -> None:
    """``torch.save`` that leaves either the old file at ``path`` or the new one, never half of
    one (a killed save)."""
    part = path.with_name(path.name + ".part")
    torch.save(value, part)
    part.replace(path)
