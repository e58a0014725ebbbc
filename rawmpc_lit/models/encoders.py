"""Encoders (paper Sec. 3.1 "Overview"): BEV -> visual tokens, ego measurement -> 4 ego tokens,
action -> 3 action tokens per step."""

from __future__ import annotations

import torch
from torch import nn

from rawmpc_lit.models.config import WorldModelConfig

EGO_SCALES = (30.0, 100.0)
"""Speed [m/s] and goal-offset [m] scales of the ego features."""


def ego_features(ego: torch.Tensor) -> torch.Tensor:
    """Translation-free, normalised ego features from the ``ego`` observation vector
    (speed, x, y, heading, yaw rate, goal dx, goal dy) -> (speed, sin h, cos h, yaw rate, goal)."""
    speed, heading, yaw_rate = ego[..., 0:1], ego[..., 3:4], ego[..., 4:5]
    goal = ego[..., 5:7] / EGO_SCALES[1]
    return torch.cat(
        [speed / EGO_SCALES[0], torch.sin(heading), torch.cos(heading), yaw_rate, goal], dim=-1
    )


EGO_FEATURES = 6


class StateEncoder(nn.Module):
    """``(bev, ego)`` -> ``(..., state_tokens, d_model)``: patch-embedded BEV tokens, then the
    ego tokens."""

    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.cfg = cfg
        self.patch = nn.Conv2d(
            cfg.bev_channels, d, kernel_size=cfg.patch_size, stride=cfg.patch_size
        )
        self.visual_pos = nn.Parameter(torch.randn(cfg.visual_tokens, d) * 0.02)
        self.ego = nn.Sequential(
            nn.Linear(EGO_FEATURES, d), nn.GELU(), nn.Linear(d, cfg.ego_tokens * d)
        )
        self.norm = nn.LayerNorm(d)

    def forward(self, bev: torch.Tensor, ego: torch.Tensor) -> torch.Tensor:
        lead = bev.shape[:-3]
        x = self.patch(bev.reshape(-1, *bev.shape[-3:]))  # (B, d, g, g)
        visual = x.flatten(2).transpose(1, 2) + self.visual_pos
        ego_tok = self.ego(ego_features(ego).reshape(-1, EGO_FEATURES))
        ego_tok = ego_tok.reshape(-1, self.cfg.ego_tokens, self.cfg.d_model)
        tokens = self.norm(torch.cat([visual, ego_tok], dim=1))
        return tokens.reshape(*lead, self.cfg.state_tokens, self.cfg.d_model)


class ActionEncoder(nn.Module):
    """``(..., 3)`` (steer, throttle, brake) -> ``(..., action_tokens, d_model)``; steer is divided
    by ``cfg.steer_scale`` first."""

    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.proj = nn.Linear(3, cfg.action_tokens * cfg.d_model)

    def forward(self, action: torch.Tensor) -> torch.Tensor:
        steer = action[..., :1] * (1.0 / self.cfg.steer_scale)
        scaled = torch.cat([steer, action[..., 1:]], dim=-1)
        out = self.proj(scaled)
        return out.reshape(*action.shape[:-1], self.cfg.action_tokens, self.cfg.d_model)
