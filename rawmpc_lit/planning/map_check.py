"""The static-map check of a predicted ego path (ours, not the paper's; ``planner.map_check``).

The road and the static obstacles (barriers) do not move: the current frame shows where they will
be for as far as it reaches. ``StaticMapCheck`` lays the ego footprint, at each pose the
world model predicts (displacement and heading change), onto the current BEV's ``road`` and
``obstacles`` layers, and raises the predicted ``off_road`` and ``collision_static`` probabilities
to what the map shows: ``E_kj <- max(E_kj, M_kj)``, with ``M`` the obstacle cover under the
footprint and one minus the road cover under its centre. Poses between two predicted steps are
interpolated so that a fast step cannot pass over a barrier. A pose outside the view adds nothing.
With ``clearance`` [m] (``planner.check_clearance``; 0 by default) the footprint is widened by it
on every side: the raster marks a cell where its centre lies in an obstacle, so an edge it shows
may lie up to a cell nearer than the centres drawn, and the cover read at the edge of a
footprint that grazes it can be near 0.
Only the events change, so the cost is still Eq. 6; vehicles, which move, are left to the model
and to ``vehicle_check``.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from highway_env.vehicle.kinematics import Vehicle

from rawmpc_lit.env.raster import BEV_CHANNELS, RasterSpec
from rawmpc_lit.models.world_model import Prediction
from rawmpc_lit.planning.predictors import History

EGO_LENGTH, EGO_WIDTH = Vehicle.LENGTH, Vehicle.WIDTH
"""The ego's footprint [m] (5 x 2)."""
POINT_SPACING = 1.25
"""The most [m] between two sample points of the footprint, along or across: no 2 m barrier fits
between them (the ego's 5 x 2 m: 5 x 3 points, 1.25 m x 1 m apart)."""
SUBSTEPS = 4
"""Poses sampled per predicted step (the step's own and ``SUBSTEPS - 1`` before it)."""


def interpolate_poses(
    displacement: torch.Tensor, heading: torch.Tensor, substeps: int = SUBSTEPS
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(..., H, 2)`` positions and ``(..., H)`` headings (from the current pose, the origin) ->
    ``(..., H, substeps, 2)`` and ``(..., H, substeps)``: each step's pose and the poses evenly
    between it and the previous one, the last sub-step being the step's own."""
    start = torch.zeros_like(displacement[..., :1, :])
    previous = torch.cat([start, displacement[..., :-1, :]], dim=-2)
    previous_heading = torch.cat([torch.zeros_like(heading[..., :1]), heading[..., :-1]], dim=-1)
    share = torch.arange(1, substeps + 1, dtype=displacement.dtype, device=displacement.device)
    share = share / substeps
    positions = previous[..., None, :] + share[:, None] * (displacement - previous)[..., None, :]
    headings = previous_heading[..., None] + share * (heading - previous_heading)[..., None]
    return positions, headings


def footprint_points(
    positions: torch.Tensor,
    headings: torch.Tensor,
    length: float = EGO_LENGTH,
    width: float = EGO_WIDTH,
) -> torch.Tensor:
    """Ego-frame (forward, right) sample points ``(..., P, 2)`` of the footprint at poses
    ``positions`` ``(..., 2)`` and ``headings`` ``(...)`` (a positive heading turns right): a
    grid over its ``length`` x ``width``, edges included, at most ``POINT_SPACING`` apart."""
    along, across = (
        torch.linspace(
            -size / 2,
            size / 2,
            math.ceil(size / POINT_SPACING) + 1,
            dtype=positions.dtype,
            device=positions.device,
        )
        for size in (length, width)
    )
    a, b = torch.meshgrid(along, across, indexing="ij")
    a, b = a.flatten(), b.flatten()
    c, s = torch.cos(headings)[..., None], torch.sin(headings)[..., None]
    forward = positions[..., None, 0] + a * c - b * s
    right = positions[..., None, 1] + a * s + b * c
    return torch.stack([forward, right], dim=-1)


def sample_layer(
    layer: torch.Tensor, points: torch.Tensor, spec: RasterSpec
) -> tuple[torch.Tensor, torch.Tensor]:
    """Bilinear samples of ``layer`` ``(B, rows, cols)`` at ego-frame points ``(B, ..., 2)``, and
    whether each point lies within the view (``raster``'s layout: row 0 farthest ahead, column 0
    on the left)."""
    b, lead = points.shape[0], points.shape[1:-1]
    flat = points.reshape(b, 1, -1, 2)
    row, col = spec.pixel_coordinates(flat[..., 0], flat[..., 1])
    u, v = (
        2.0 * (col + 0.5) / spec.cols - 1.0,
        2.0 * (row + 0.5) / spec.rows - 1.0,
    )  # align_corners=False
    grid = torch.stack([u, v], dim=-1)
    values = F.grid_sample(layer[:, None], grid, align_corners=False, padding_mode="border")
    inside = (u.abs() <= 1.0) & (v.abs() <= 1.0)
    return values.reshape(b, *lead), inside.reshape(b, *lead)


def map_events(
    bev: torch.Tensor,
    displacement: torch.Tensor,
    heading: torch.Tensor,
    spec: RasterSpec,
    clearance: float = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """What the current frame ``bev`` ``(B, C, rows, cols)`` says of the predicted poses
    ``(B, N, H, 2)``, ``(B, N, H)``: the obstacle cover under the footprint widened by
    ``clearance`` [m] on every side and the off-road share under its centre, each the maximum
    over the step's sub-steps, ``(B, N, H)`` in [0, 1]."""
    if clearance < 0:
        raise ValueError(f"clearance is a distance [m], >= 0: got {clearance}")
    bev = bev.to(displacement.dtype)
    obstacles = bev[:, BEV_CHANNELS.index("obstacles")]
    road = bev[:, BEV_CHANNELS.index("road")]
    positions, headings = interpolate_poses(displacement, heading)
    points = footprint_points(
        positions, headings, EGO_LENGTH + 2 * clearance, EGO_WIDTH + 2 * clearance
    )  # (B, N, H, S, P, 2)
    cover, inside = sample_layer(obstacles, points, spec)
    static = torch.where(inside, cover, 0.0).clamp(0.0, 1.0).amax(dim=(-1, -2))
    surface, centre_inside = sample_layer(road, positions, spec)  # (B, N, H, S)
    off_road = torch.where(centre_inside, 1.0 - surface, 0.0).clamp(0.0, 1.0).amax(dim=-1)
    return static, off_road


class StaticMapCheck:
    """What the current frame's static layers say of the predicted path: its
    ``collision_static`` and ``off_road`` (module docstring; a ``PathCheck`` of ``checked``),
    keeping ``clearance`` [m] from the obstacles."""

    def __init__(self, spec: RasterSpec, clearance: float = 0.0) -> None:
        if clearance < 0:
            raise ValueError(f"planner.check_clearance is a distance [m], >= 0: got {clearance}")
        self.spec, self.clearance = spec, clearance

    def __call__(self, context: History, prediction: Prediction) -> dict[str, torch.Tensor]:
        static, off_road = map_events(
            context.bev[:, -1],
            prediction.displacement,
            prediction.heading_change,
            self.spec,
            self.clearance,
        )
        return {"collision_static": static, "off_road": off_road}
