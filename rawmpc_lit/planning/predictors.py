"""The two things predictive control can roll candidates out with.

- ``LearnedPredictor``: the world model, on an observed history (what RaWMPC runs).
- ``OraclePredictor``: copies of the simulator itself (the privileged upper bound). Each
  candidate is executed in its own deep copy of the scenario; the events are the ones the
  simulator really produces.

Both return a ``Prediction`` with displacements in the ego frame at planning time, and the goal
in that frame, so one cost function serves both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from rawmpc_lit.env.driving import DrivingScenario
from rawmpc_lit.env.observation import to_frame
from rawmpc_lit.models.world_model import Prediction, WorldModel


@dataclass
class History:
    """The last ``h`` observations and the ``h - 1`` actions executed between them (batched)."""

    bev: torch.Tensor
    """``(B, h, C, H, W)``"""
    ego: torch.Tensor
    """``(B, h, 7)``"""
    actions: torch.Tensor
    """``(B, h - 1, 3)``"""


class LearnedPredictor:
    """The world model under ``inference_mode``; ``masks`` also decodes the predicted
    segmentation of every step (for explanations; planning itself does not need it)."""

    def __init__(self, model: WorldModel, masks: bool = False) -> None:
        self.model = model
        self.masks = masks

    def predict_candidates(self, context: History, candidates: torch.Tensor) -> Prediction:
        was_training = self.model.training
        self.model.eval()
        try:
            with torch.inference_mode():
                return self.model.predict(
                    context.bev, context.ego, context.actions, candidates, masks=self.masks
                )
        finally:
            self.model.train(was_training)

    def goal(self, context: History) -> torch.Tensor:
        """The goal offset of the current ego vector: already in the current ego frame."""
        return context.ego[:, -1, 5:7]


class OraclePredictor:
    """Rolls candidates out in copies of a live scenario (context: the env, batch of one)."""

    def predict_candidates(self, context: DrivingScenario, candidates: torch.Tensor) -> Prediction:
        if candidates.shape[0] != 1:
            raise ValueError("the oracle plans for one simulator state at a time (B = 1)")
        env = context.unwrapped
        origin, heading = env.vehicle.position.copy(), float(env.vehicle.heading)
        n, horizon = candidates.shape[1:3]
        events = np.zeros((n, horizon, len(env.events.as_array())), dtype=np.float32)
        displacement = np.zeros((n, horizon, 2), dtype=np.float32)
        speed = np.zeros((n, horizon), dtype=np.float32)
        heading_change = np.zeros((n, horizon), dtype=np.float32)
        plans = candidates[0].detach().cpu().numpy()
        for i in range(n):
            sim = env.fork()
            for k in range(horizon):
                sim.step(plans[i, k])
                ego = sim.vehicle
                events[i, k] = sim.events.as_array()
                displacement[i, k] = to_frame(origin, heading, ego.position)
                speed[i, k] = ego.speed
                heading_change[i, k] = np.arctan2(
                    np.sin(ego.heading - heading), np.cos(ego.heading - heading)
                )
        as_tensor = lambda a: torch.from_numpy(a)[None]  # noqa: E731
        return Prediction(
            events=as_tensor(events),
            displacement=as_tensor(displacement),
            speed=as_tensor(speed),
            heading_change=as_tensor(heading_change),
        )

    def goal(self, context: DrivingScenario) -> torch.Tensor:
        env = context.unwrapped
        goal = to_frame(env.vehicle.position, float(env.vehicle.heading), env.route_tracker.goal)
        return torch.tensor(goal, dtype=torch.float32)[None]
