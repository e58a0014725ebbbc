"""Predictive control (paper Eq. 1): roll every candidate out, pick the one of least cost."""

from __future__ import annotations

from collections.abc import Collection, Mapping
from dataclasses import dataclass
from typing import Protocol

import torch

from rawmpc_lit.models.world_model import Prediction
from rawmpc_lit.planning.cost import CostBreakdown, risk_aware_cost


class Predictor(Protocol):
    """Anything that rolls candidates out: the learned world model or the simulator oracle."""

    def predict_candidates(self, context: object, candidates: torch.Tensor) -> Prediction: ...

    def goal(self, context: object) -> torch.Tensor: ...


@dataclass
class Plan:
    """The decision and its explanation, for ``B`` states and ``N`` candidates each."""

    index: torch.Tensor
    """``(B,)`` the chosen candidate ``n*``."""
    actions: torch.Tensor
    """``(B, H, 3)`` the chosen sequence ``A*``."""
    candidates: torch.Tensor
    cost: CostBreakdown
    prediction: Prediction


class PredictiveController:
    """``n* = argmin_n C(s^n_{t+1:t+H})`` over the candidates (Eq. 1).

    With ``action_selection=False`` (Table 4, 'w/o action selection') the first candidate is
    executed as proposed; the rollout is still computed so that its cost can be reported.
    """

    def __init__(
        self,
        predictor: Predictor,
        weights: Mapping[str, float],
        action_selection: bool = True,
        horizon: int | None = None,
        num_candidates: int | None = None,
        terminal_events: Collection[str] = (),
    ) -> None:
        for name, value in (("horizon", horizon), ("num_candidates", num_candidates)):
            if value is not None and value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")
        self.predictor = predictor
        self.weights = dict(weights)
        self.action_selection = action_selection
        self.horizon = horizon
        self.num_candidates = num_candidates
        self.terminal_events = tuple(terminal_events)

    @classmethod
    def from_config(cls, predictor: Predictor, cfg: Mapping) -> PredictiveController:
        """From a ``planner`` config node (``conf/planner/``)."""
        return cls(
            predictor,
            cfg["event_weights"],
            action_selection=cfg["action_selection"],
            horizon=cfg["horizon"],
            num_candidates=cfg["num_candidates"],
            terminal_events=cfg["terminal_events"],
        )

    def plan(self, context: object, candidates: torch.Tensor) -> Plan:
        """``candidates`` ``(B, N, H, 3)``; ``N`` and ``H`` must match the planner's, if set."""
        if candidates.ndim != 4 or candidates.shape[-1] != 3:
            raise ValueError(f"candidates must be (B, N, H, 3), got {tuple(candidates.shape)}")
        n, horizon = candidates.shape[1:3]
        if (self.num_candidates or n, self.horizon or horizon) != (n, horizon):
            raise ValueError(
                f"the planner takes N={self.num_candidates} candidates of H={self.horizon} steps, "
                f"got N={n}, H={horizon}"
            )
        prediction = self.predictor.predict_candidates(context, candidates)
        cost = risk_aware_cost(
            self.predictor.goal(context),
            prediction.displacement,
            prediction.events,
            self.weights,
            terminal=self.terminal_events,
        )
        if self.action_selection:
            index = torch.argmin(cost.total, dim=1)
        else:
            index = torch.zeros(candidates.shape[0], dtype=torch.long, device=candidates.device)
        actions = candidates[torch.arange(candidates.shape[0]), index]
        return Plan(index, actions, candidates, cost, prediction)
