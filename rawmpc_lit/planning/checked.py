"""The world model's rollout checked against the current frame (ours, not the paper's).

A ``PathCheck`` reads the current frame and the predicted ego poses and says, per candidate and
step, how likely some events are: ``StaticMapCheck`` (``planner.map_check``) the barriers and the
road's edge, ``VehicleCheck`` (``planner.vehicle_check``) the vehicles in view moved on at their
velocity. ``CheckedPredictor`` raises the model's event probabilities to what its checks find,
``E_kj <- max(E_kj, M_kj)``; the cost is still Eq. 6. With ``kinematic_ego``
(``planner.kinematic_ego``) the ego's poses and speed come from its known kinematics
(``ego_kinematics``) instead of the model, before the checks read them.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol

import torch

from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.env.raster import RasterSpec
from rawmpc_lit.models.world_model import Prediction, WorldModel
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.planning.map_check import StaticMapCheck
from rawmpc_lit.planning.predictors import History, LearnedPredictor
from rawmpc_lit.planning.vehicle_check import VehicleCheck


class PathCheck(Protocol):
    def __call__(self, context: History, prediction: Prediction) -> dict[str, torch.Tensor]:
        """Event name -> ``(B, N, H)`` probabilities in [0, 1] of the predicted poses."""
        ...


class CheckedPredictor:
    """``LearnedPredictor``'s rollout with the events its ``checks`` cover raised to what they
    find and, with ``kinematic_ego``, the ego's motion from ``kinematics`` (module docstring;
    given, or set from the scenario by ``PlanningAgent.reset``)."""

    def __init__(
        self,
        inner: LearnedPredictor,
        checks: Sequence[PathCheck],
        kinematic_ego: bool = False,
        kinematics: EgoKinematics | None = None,
    ) -> None:
        self.inner = inner
        self.checks = tuple(checks)
        self.kinematic_ego = kinematic_ego
        self.kinematics = kinematics

    @property
    def model(self) -> WorldModel:
        return self.inner.model

    @property
    def masks(self) -> bool:
        """``LearnedPredictor.masks``: also decode the predicted segmentation (explanations)."""
        return self.inner.masks

    @masks.setter
    def masks(self, value: bool) -> None:
        self.inner.masks = value

    def predict_candidates(self, context: History, candidates: torch.Tensor) -> Prediction:
        prediction = self.inner.predict_candidates(context, candidates)
        if self.kinematic_ego:
            if self.kinematics is None:
                raise RuntimeError(
                    "planner.kinematic_ego needs the scenario's kinematics: reset the agent with "
                    "its env first"
                )
            motion = self.kinematics.rollout(context.ego[:, -1, 0], candidates)
            prediction.displacement, prediction.heading_change, prediction.speed = motion
        events = prediction.events.clone()
        for check in self.checks:
            for name, found in check(context, prediction).items():
                j = EVENT_TYPES.index(name)
                events[..., j] = torch.maximum(events[..., j], found.to(events.dtype))
        prediction.events = events
        return prediction

    def goal(self, context: History) -> torch.Tensor:
        return self.inner.goal(context)


def path_checks(
    planner: Mapping[str, Any], sensor: RasterSpec, step_seconds: float
) -> list[PathCheck]:
    """The checks a complete planner config (``planning.settings``) asks for (``map_check``,
    ``vehicle_check``; off by default: the paper plans with the model alone), each keeping
    ``check_clearance`` [m] from what it checks against."""
    checks: list[PathCheck] = []
    clearance = planner["check_clearance"]
    if planner["map_check"]:
        checks.append(StaticMapCheck(sensor, clearance))
    if planner["vehicle_check"]:
        checks.append(
            VehicleCheck(sensor, step_seconds, planner["vehicle_check_braking"], clearance)
        )
    return checks


def world_model_predictor(
    model: WorldModel,
    checks: Sequence[PathCheck] = (),
    kinematic_ego: bool = False,
    kinematics: EgoKinematics | None = None,
) -> LearnedPredictor | CheckedPredictor:
    """The world model's predictor as the agent plans with it: checked by ``checks``, if any,
    and with the ego's kinematics, if ``kinematic_ego`` (``kinematics``, or the scenario's once
    the agent is reset)."""
    predictor = LearnedPredictor(model)
    if not checks and not kinematic_ego:
        return predictor
    return CheckedPredictor(predictor, checks, kinematic_ego, kinematics)
