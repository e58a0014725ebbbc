"""The risk-aware cost of a predicted rollout (paper Eq. 5-6) and its breakdown by term."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import torch

from rawmpc_lit.env.events import EVENT_TYPES


def horizon_weights(horizon: int, device: torch.device | None = None) -> torch.Tensor:
    """``eta_k = max(2^(-k+1), 1/8)`` for ``k = 1..H`` (Eq. 6): 1, 1/2, 1/4, 1/8, 1/8, ..."""
    k = torch.arange(1, horizon + 1, dtype=torch.float32, device=device)
    return torch.clamp(2.0 ** (1 - k), min=1.0 / 8)


def progress(goal: torch.Tensor, positions: torch.Tensor) -> torch.Tensor:
    """Eq. 5, ``D_k = ||p* - p_{k-1}|| - ||p* - p_k||`` with ``p_0`` the current position.

    ``goal`` ``(..., 2)`` and ``positions`` ``(..., H, 2)`` in one frame whose origin is the
    current position (the ego frame at planning time). Returns ``(..., H)`` [m].
    """
    distance = torch.linalg.vector_norm(goal[..., None, :] - positions, dim=-1)
    start = torch.linalg.vector_norm(goal, dim=-1)[..., None].expand_as(distance[..., :1])
    previous = torch.cat([start, distance[..., :-1]], dim=-1)
    return previous - distance


@dataclass
class CostBreakdown:
    """``total`` ``(..., N)`` and, per term, its weighted sum over the horizon ``(..., N)``
    (``progress`` enters negated, as in Eq. 6) and per step ``(..., N, H)``."""

    total: torch.Tensor
    terms: dict[str, torch.Tensor]
    per_step: dict[str, torch.Tensor]


def risk_aware_cost(
    goal: torch.Tensor,
    positions: torch.Tensor,
    events: torch.Tensor,
    weights: Mapping[str, float],
    event_types: Sequence[str] = EVENT_TYPES,
) -> CostBreakdown:
    """Eq. 6, ``C = sum_k eta_k (-D_k + sum_j lambda_j E_kj)``.

    ``goal`` ``(B, 2)``; ``positions`` ``(B, N, H, 2)``; ``events`` ``(B, N, H, alpha)``
    probabilities in ``event_types`` order; ``weights`` the ``lambda_j`` by event name.
    """
    missing = set(event_types) - set(weights)
    if missing:
        raise ValueError(f"no cost weight for events {sorted(missing)}")
    eta = horizon_weights(positions.shape[-2], positions.device)
    per_step = {"progress": -progress(goal[:, None], positions)}
    for j, name in enumerate(event_types):
        per_step[name] = weights[name] * events[..., j]
    terms = {name: (eta * value).sum(-1) for name, value in per_step.items()}
    return CostBreakdown(total=sum(terms.values()), terms=terms, per_step=per_step)
