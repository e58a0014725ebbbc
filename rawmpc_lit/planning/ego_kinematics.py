"""The ego's own motion under a candidate, from its known kinematics (ours, not the paper's;
``planner.kinematic_ego``).

The world model predicts the ego's displacement, heading change and speed with the events; the
path checks (``checked``) are only as good as those poses. The ego's dynamics are not unknown to
its driver: highway-env moves it by the kinematic bicycle (``Vehicle.step``: slip angle
``beta = atan(tan(delta) / 2)``, ``p += v [cos(psi + beta), sin(psi + beta)] dt``,
``psi += v sin(beta) / (L / 2) dt``, ``v += a dt``, the acceleration pulled back above the speed
limit and ``EgoVehicle`` never reversing), at every simulation frame, with ``DrivingAction``'s
controls (``a = friction (throttle a_max - brake b_max)``, ``delta = steer delta_max``).
``EgoKinematics`` integrates the same, frame by frame, for every candidate at once. It ignores
collisions, which are the events' job. The proposer's labels are ranked with the same motion
(``stages.labels.collection_kinematics``), where the buffer was collected with one kinematics:
its frames do not say which scenario or weather they were driven in.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch
from highway_env.vehicle.kinematics import Vehicle

from rawmpc_lit.env.action import ACTION_HIGH, ACTION_LOW, acceleration_of


@dataclass(frozen=True)
class EgoKinematics:
    """The ego's actuator limits and integration steps, as the scenario drives it."""

    max_acceleration: float
    max_braking: float
    max_steering: float
    friction: float
    frame_seconds: float
    frames_per_step: int
    length: float = Vehicle.LENGTH
    max_speed: float = Vehicle.MAX_SPEED

    @classmethod
    def of(cls, env: Any) -> EgoKinematics:
        """The kinematics of a scenario env's ego (its ``DrivingAction`` and frequencies)."""
        env = env.unwrapped
        action, config = env.action_type, env.config
        return cls(
            max_acceleration=action.max_acceleration,
            max_braking=action.max_braking,
            max_steering=action.max_steering,
            friction=action.friction,
            frame_seconds=1.0 / config["simulation_frequency"],
            frames_per_step=int(config["simulation_frequency"] // config["policy_frequency"]),
            length=env.vehicle.LENGTH,
        )

    def rollout(
        self, speed: torch.Tensor, candidates: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """From the current speed ``(B,)`` [m/s] and candidates ``(B, N, H, 3)``: the ego's
        displacement in the current ego frame ``(B, N, H, 2)`` (forward, right), its heading
        change ``(B, N, H)`` (positive to the right) and its speed ``(B, N, H)``, at each step's
        end."""
        low = torch.as_tensor(ACTION_LOW, dtype=candidates.dtype, device=candidates.device)
        high = torch.as_tensor(ACTION_HIGH, dtype=candidates.dtype, device=candidates.device)
        steer, throttle, brake = candidates.clamp(low, high).unbind(-1)
        acceleration = acceleration_of(self, throttle, brake)
        beta = torch.atan(0.5 * torch.tan(steer * self.max_steering))
        b, n, horizon = candidates.shape[:3]
        v = speed.to(candidates.dtype)[:, None].expand(b, n).clone()
        x, y, psi = torch.zeros_like(v), torch.zeros_like(v), torch.zeros_like(v)
        dt = self.frame_seconds
        out = torch.empty(4, b, n, horizon, dtype=candidates.dtype, device=candidates.device)
        for k in range(horizon):
            for _ in range(self.frames_per_step):
                a = acceleration[..., k]
                a = torch.where(v > self.max_speed, torch.clamp(a, max=self.max_speed - v), a)
                x = x + v * torch.cos(psi + beta[..., k]) * dt
                y = y + v * torch.sin(psi + beta[..., k]) * dt
                psi = psi + v * torch.sin(beta[..., k]) / (self.length / 2) * dt
                v = torch.clamp(v + a * dt, min=0.0)  # EgoVehicle brakes to a stop
            out[:, ..., k] = torch.stack([x, y, psi, v])
        return torch.stack([out[0], out[1]], dim=-1), out[2], out[3]
