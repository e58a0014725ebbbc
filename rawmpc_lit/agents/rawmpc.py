"""The RaWMPC agent: propose, roll out, pick the least-cost sequence, execute, replan.

``N`` proposals from the distilled cVAE -> world-model rollout -> argmin cost (Eq. 1) -> the
first ``replan_every`` actions of the chosen sequence are executed before planning again
(receding horizon; 1 by default: replan at every policy step, 0.5 s). With
``action_selection=False`` the first proposal is executed as it is (Table 4, last row).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
import torch

from rawmpc_lit.agents.history import HistoryTracker
from rawmpc_lit.models.proposer import ActionProposer
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.candidates import CandidateSampler
from rawmpc_lit.planning.checked import PathCheck, world_model_predictor
from rawmpc_lit.planning.controller import Plan, PredictiveController
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.planning.predictors import History

Proposals = Callable[[dict[str, np.ndarray]], torch.Tensor]
"""Maps the current observation to ``(1, N, H, 3)`` candidate sequences."""


class PlanningAgent:
    """Predictive control over the candidates ``proposals`` makes (one env). With ``checks``
    (ours), the world model's event predictions are raised to what the current frame shows of
    each predicted path (``planning.checked``: the map, the vehicles); with ``kinematic_ego``
    (ours) the ego's predicted motion is its known kinematics', read from the scenario at
    ``reset``; ``terminal_events`` (ours) are the events that end a route in the cost
    (``planning.cost.risk_aware_cost``)."""

    env_config: Mapping[str, Any] = {}
    controller: PredictiveController

    def __init__(
        self,
        world_model: WorldModel,
        proposals: Proposals,
        weights: Mapping[str, float],
        horizon: int,
        num_candidates: int,
        action_selection: bool = True,
        replan_every: int = 1,
        checks: Sequence[PathCheck] = (),
        kinematic_ego: bool = False,
        terminal_events: Sequence[str] = (),
    ) -> None:
        if not 1 <= replan_every <= horizon:
            raise ValueError(f"replan_every must be in [1, horizon={horizon}], got {replan_every}")
        self.controller = PredictiveController(
            world_model_predictor(world_model, checks, kinematic_ego),
            weights,
            action_selection,
            horizon,
            num_candidates,
            terminal_events,
        )
        self.proposals = proposals
        self.replan_every = replan_every
        self.kinematic_ego = kinematic_ego
        self.history_length = world_model.cfg.history
        self.reset()

    @property
    def world_model(self) -> WorldModel:
        return self.controller.predictor.model

    def reset(self, env: Any = None) -> None:
        if env is not None and self.kinematic_ego:
            self.controller.predictor.kinematics = EgoKinematics.of(env)
        self.history = HistoryTracker(1, self.history_length)
        self.last_plan: Plan | None = None
        self.last_context: History | None = None
        """The history ``last_plan`` was made from."""
        self._queue: list[np.ndarray] = []

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        new = np.array([self.history.bev is None or info.get("time", 1.0) == 0.0])
        if new[0]:
            self._queue = []
        self.history.observe(obs["bev"][None], obs["ego"][None], new)
        if not self._queue:
            self.last_context = self.history.batch()
            self.last_plan = self.controller.plan(self.last_context, self.proposals(obs))
            self._queue = list(self.last_plan.actions[0, : self.replan_every].numpy())
        action = np.asarray(self._queue.pop(0), dtype=np.float32)
        self.history.act(action[None])
        return action


def proposer_proposals(
    proposer: ActionProposer, n: int, seed: int = 0, temperature: float = 1.0
) -> Proposals:
    """``n`` candidates decoded from the distilled proposer's conditional prior, its standard
    deviation scaled by ``temperature``."""
    generator = torch.Generator().manual_seed(seed)
    proposer.eval()

    def propose(obs: dict[str, np.ndarray]) -> torch.Tensor:
        with torch.inference_mode():
            bev, ego = torch.from_numpy(obs["bev"])[None], torch.from_numpy(obs["ego"])[None]
            return proposer.propose(bev, ego, n, generator, temperature).clone()

    return propose


def random_proposals(n: int, horizon: int, seed: int = 0) -> Proposals:
    """``n`` random smooth candidates (the random-candidate agent, no proposer)."""
    sampler, rng = CandidateSampler(), np.random.default_rng(seed)
    return lambda obs: torch.from_numpy(sampler.sample(n, horizon, rng))[None]


STOP_ACTION = (0.0, 0.0, 1.0)
"""Steer straight, no throttle, full brake: the stop candidate's action at every step."""


def stop_proposal(horizon: int) -> Proposals:
    """One candidate that brakes fully to a standstill and stays there (``STOP_ACTION`` for
    ``horizon`` steps; ours): beside sampled candidates, the selection always holds one that
    stops where it stands, whatever the sampler proposes."""
    stop = torch.tensor(STOP_ACTION, dtype=torch.float32).expand(1, 1, horizon, 3)
    return lambda obs: stop.clone()


def joined_proposals(*sources: Proposals) -> Proposals:
    """The candidates of every source, one after the other (the first source's come first)."""
    return lambda obs: torch.cat([source(obs) for source in sources], dim=1)
