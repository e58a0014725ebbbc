"""The constant-velocity traffic check of a predicted ego path (ours, not the paper's;
``planner.vehicle_check``).

The current frame shows the vehicles in view and, in its two velocity channels, how fast each
moves relative to the ego (``raster``: ``(v - v_ego) @ R / VELOCITY_SCALE``, the ego's own
velocity being its speed along its heading). ``vehicle_events`` moves every vehicle cell on at
its vehicle's velocity and lays the ego footprint, at each pose the world model predicts, over
them: ``collision_vehicle`` is 1 at a step where some cell lies under the footprint at that
step's time, or between it and the previous step (poses and times interpolated as in
``map_check``). A cell stands for a square of one ``resolution``, so the footprint is widened by
half of one. This is what happens if everyone in view holds speed and heading; turning and
vehicles out of view are left to the world model. With ``braking`` [m/s²]
(``planner.vehicle_check_braking``; 0 by default) each vehicle cell ahead of the ego is also moved
on braking at that rate along its velocity until it stops, and a step meets a vehicle if either
future does: the lead vehicle that brakes, which the constant-velocity future misses. With
``clearance`` [m] (``planner.check_clearance``; 0 by default) the footprint is widened by it more
on every side: the raster marks a cell where its centre lies in a vehicle, so a vehicle may reach
up to a cell beyond the centres it shows, half a cell beyond the square the check lays around
each, and a path that grazes it there goes unseen.
"""

from __future__ import annotations

import torch

from rawmpc_lit.env.raster import BEV_CHANNELS, VELOCITY_CHANNELS, VELOCITY_SCALE, RasterSpec
from rawmpc_lit.models.world_model import Prediction
from rawmpc_lit.planning.map_check import EGO_LENGTH, EGO_WIDTH, SUBSTEPS, interpolate_poses
from rawmpc_lit.planning.predictors import History


def vehicle_cells(
    bev: torch.Tensor, ego_speed: torch.Tensor, spec: RasterSpec
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The vehicle cells of frames ``bev`` ``(B, C, rows, cols)``: their centres and absolute
    velocities in the ego frame ``(B, M, 2)`` (forward, right), and which of the ``M`` slots hold
    a cell ``(B, M)`` (``M``: the most cells of any frame)."""
    b = bev.shape[0]
    occupied = bev[:, BEV_CHANNELS.index("vehicles")].reshape(b, -1) > 0.5
    m = int(occupied.sum(-1).max())
    slots = torch.topk(occupied.to(torch.uint8), m, dim=-1).indices  # occupied cells first
    held = occupied.gather(1, slots)
    centres = torch.as_tensor(spec.cell_centres(), dtype=bev.dtype, device=bev.device)
    position = centres.reshape(-1, 2)[slots]
    channels = [spec.channels.index(name) for name in VELOCITY_CHANNELS]
    relative = bev[:, channels].reshape(b, 2, -1).gather(2, slots[:, None].expand(b, 2, m))
    velocity = relative.transpose(1, 2) * VELOCITY_SCALE
    velocity[..., 0] += ego_speed[:, None]
    return position, velocity, held


def braked_positions(
    position: torch.Tensor, velocity: torch.Tensor, times: torch.Tensor, braking: float
) -> torch.Tensor:
    """Cells at ``position`` ``(B, M, 2)`` moving at ``velocity`` ``(B, M, 2)`` that brake at
    ``braking`` [m/s²] along it until they stop: where they are at ``times`` ``(H, S)`` [s]
    ``(B, M, H, S, 2)``."""
    speed = torch.linalg.vector_norm(velocity, dim=-1)  # (B, M)
    direction = velocity / speed.clamp_min(1e-6)[..., None]
    moving = torch.minimum(times, (speed / braking)[..., None, None])  # (B, M, H, S)
    travelled = speed[..., None, None] * moving - braking / 2 * moving**2
    return position[:, :, None, None] + direction[:, :, None, None] * travelled[..., None]


def vehicle_events(
    bev: torch.Tensor,
    ego_speed: torch.Tensor,
    displacement: torch.Tensor,
    heading: torch.Tensor,
    spec: RasterSpec,
    step_seconds: float,
    length: float = EGO_LENGTH,
    width: float = EGO_WIDTH,
    braking: float = 0.0,
    clearance: float = 0.0,
) -> torch.Tensor:
    """Whether the predicted poses ``(B, N, H, 2)``, ``(B, N, H)`` meet a vehicle of the current
    frame ``bev`` moved on at constant velocity, or ahead of the ego braking at ``braking``
    [m/s²] if positive, or come within ``clearance`` [m] of one (module docstring): ``(B, N, H)``
    in {0, 1}. ``ego_speed`` ``(B,)`` [m/s]; ``step_seconds``: the time between two predicted
    steps."""
    if braking < 0:
        raise ValueError(f"braking is a deceleration [m/s²], >= 0: got {braking}")
    if clearance < 0:
        raise ValueError(f"clearance is a distance [m], >= 0: got {clearance}")
    bev, ego_speed = bev.to(displacement.dtype), ego_speed.to(displacement.dtype)
    position, velocity, held = vehicle_cells(bev, ego_speed, spec)
    horizon = displacement.shape[-2]
    poses, headings = interpolate_poses(displacement, heading)  # (B, N, H, S, 2), (B, N, H, S)
    share = torch.arange(1, SUBSTEPS + 1, dtype=poses.dtype, device=poses.device) / SUBSTEPS
    steps = torch.arange(horizon, dtype=poses.dtype, device=poses.device)
    times = (steps[:, None] + share) * step_seconds  # (H, S)
    moved = position[:, :, None, None] + velocity[:, :, None, None] * times[..., None]
    if braking > 0:
        moved = torch.cat([moved, braked_positions(position, velocity, times, braking)], dim=1)
        held = torch.cat([held, held & (position[..., 0] > 0)], dim=1)
    offset = moved[:, None].movedim(2, -2) - poses[..., None, :]  # (B, N, H, S, M, 2)
    c, s = torch.cos(headings)[..., None], torch.sin(headings)[..., None]
    along = offset[..., 0] * c + offset[..., 1] * s
    across = offset[..., 1] * c - offset[..., 0] * s
    margin = spec.resolution / 2 + clearance
    under = (along.abs() <= length / 2 + margin) & (across.abs() <= width / 2 + margin)
    under = under & held[:, None, None, None]
    return under.any(dim=-1).any(dim=-1).to(displacement.dtype)


class VehicleCheck:
    """The traffic check as a ``PathCheck`` (``checked``): the predicted path's
    ``collision_vehicle`` against the current frame's vehicles at constant velocity, and those
    ahead also braking at ``braking`` [m/s²] if positive, keeping ``clearance`` [m] from them."""

    def __init__(
        self,
        spec: RasterSpec,
        step_seconds: float,
        braking: float = 0.0,
        clearance: float = 0.0,
    ) -> None:
        if step_seconds <= 0:
            raise ValueError(f"step_seconds must be positive, got {step_seconds}")
        if braking < 0:
            raise ValueError(
                f"planner.vehicle_check_braking is a deceleration [m/s²], >= 0: got {braking}"
            )
        if clearance < 0:
            raise ValueError(f"planner.check_clearance is a distance [m], >= 0: got {clearance}")
        if not spec.velocity_channels:
            raise ValueError(
                "planner.vehicle_check needs the sensor's velocity channels "
                "(env.config.observation.velocity_channels=true)"
            )
        self.spec, self.step_seconds = spec, step_seconds
        self.braking, self.clearance = braking, clearance

    def __call__(self, context: History, prediction: Prediction) -> dict[str, torch.Tensor]:
        hit = vehicle_events(
            context.bev[:, -1],
            context.ego[:, -1, 0],
            prediction.displacement,
            prediction.heading_change,
            self.spec,
            self.step_seconds,
            braking=self.braking,
            clearance=self.clearance,
        )
        return {"collision_vehicle": hit}
