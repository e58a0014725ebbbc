"""The risk-aware cost of a predicted rollout (paper Eq. 5-6) and its breakdown by term."""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence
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


def ended_by_step(events: torch.Tensor) -> torch.Tensor:
    """``F_k = 1 - prod_{i<=k} (1 - E_i)`` along the horizon (dim -1): the probability that an
    event that ends the route has happened by step ``k``, from its per-step probabilities."""
    return 1.0 - torch.cumprod(1.0 - events.clamp(0.0, 1.0), dim=-1)


def risk_aware_cost(
    goal: torch.Tensor,
    positions: torch.Tensor,
    events: torch.Tensor,
    weights: Mapping[str, float],
    event_types: Sequence[str] = EVENT_TYPES,
    terminal: Collection[str] = (),
) -> CostBreakdown:
    """Eq. 6, ``C = sum_k eta_k (-D_k + sum_j lambda_j E_kj)``.

    ``goal`` ``(B, 2)``; ``positions`` ``(B, N, H, 2)``; ``events`` ``(B, N, H, alpha)``
    probabilities in ``event_types`` order; ``weights`` the ``lambda_j`` by event name.

    ``terminal`` (ours; empty: the paper's) names events that end the route, as a collision
    ends one here: a rollout that meets one stays ended. Such an event's ``E_kj`` becomes
    ``ended_by_step``'s ``F_kj``, and ``D_k`` counts only if no terminal event has happened by
    step ``k``: ``D_k prod_{j in terminal} (1 - F_kj)``. Without it a collision late in the
    horizon costs ``lambda_j / 8`` once, and the rollout's progress past it counts in full.
    """
    missing = set(event_types) - set(weights)
    if missing:
        raise ValueError(f"no cost weight for events {sorted(missing)}")
    unknown = set(terminal) - set(event_types)
    if unknown:
        raise ValueError(f"terminal events {sorted(unknown)} are not among {list(event_types)}")
    eta = horizon_weights(positions.shape[-2], positions.device)
    gained = progress(goal[:, None], positions)
    per_step: dict[str, torch.Tensor] = {}
    for j, name in enumerate(event_types):
        probability = events[..., j]
        if name in terminal:
            probability = ended_by_step(probability)
            gained = gained * (1.0 - probability)
        per_step[name] = weights[name] * probability
    per_step = {"progress": -gained, **per_step}
    terms = {name: (eta * value).sum(-1) for name, value in per_step.items()}
    return CostBreakdown(total=sum(terms.values()), terms=terms, per_step=per_step)
