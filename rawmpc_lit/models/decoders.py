"""The three decoders of a predicted state (paper Sec. 3.1 "Semantic-Guided Decoding")."""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from rawmpc_lit.models.config import WorldModelConfig

EGO_TARGETS = ("speed", "dx", "dy", "dheading")
"""The ego decoder's outputs, each divided by its ``WorldModelConfig.ego_target_scales``."""


class SegmentationDecoder(nn.Module):
    """Eq. 3, SegViT-style: learnable class queries attend to the predicted visual tokens; the
    query-token similarities ``Z_c = Q_c K_c^T`` are the semantic attention logits (Eq. 4), and
    the masks come from query similarity with per-cell keys read out of each token (attention to
    mask at cell resolution)."""

    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.cfg = cfg
        self.queries = nn.Parameter(torch.randn(cfg.num_classes, d) * 0.02)
        self.cross = nn.MultiheadAttention(d, cfg.heads, batch_first=True)
        self.norm_q = nn.LayerNorm(d)
        self.ff = nn.Sequential(nn.Linear(d, 2 * d), nn.GELU(), nn.Linear(2 * d, d))
        self.to_q = nn.Linear(d, d)
        self.to_k = nn.Linear(d, d)
        self.to_mask_q = nn.Linear(d, cfg.seg_key_dim)
        self.to_cell_keys = nn.Linear(d, cfg.patch_size**2 * cfg.seg_key_dim)

    def forward(
        self, visual: torch.Tensor, masks: bool = True
    ) -> tuple[torch.Tensor, torch.Tensor | None]:
        """``visual`` ``(B, P, d)`` -> ``Z_c`` ``(B, classes, P)`` and, if asked, mask logits
        ``(B, classes, H, W)``."""
        b = visual.shape[0]
        q = self.queries.expand(b, -1, -1)
        q = self.norm_q(q + self.cross(q, visual, visual, need_weights=False)[0])
        q = q + self.ff(q)
        z_c = self.to_q(q) @ self.to_k(visual).transpose(1, 2) / math.sqrt(q.shape[-1])
        if not masks:
            return z_c, None
        cfg = self.cfg
        g, p, e = cfg.grid, cfg.patch_size, cfg.seg_key_dim
        keys = self.to_cell_keys(visual).view(b, g, g, p, p, e)
        keys = keys.permute(0, 1, 3, 2, 4, 5).reshape(b, g * p, g * p, e)  # unpatchify
        logits = torch.einsum("bce,bhwe->bchw", self.to_mask_q(q), keys) / math.sqrt(e)
        return z_c, logits


class EventDecoder(nn.Module):
    """Eq. 4: ``E = sigmoid(softmax(W_e * [Z_e, pad(Z_c)]) V_e)``.

    ``Z_e = Q_e K_e^T`` are the event queries' attention logits over the predicted state tokens,
    ``Z_c`` the segmentation decoder's logits over the visual tokens, zero-padded over the ego
    tokens; ``W_e`` is a 1x1 convolution over the stacked logit maps. Without semantic guidance
    the ``Z_c`` maps are zeros: the input changes, the parameters do not.
    """

    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.cfg = cfg
        self.queries = nn.Parameter(torch.randn(cfg.num_events, d) * 0.02)
        self.to_k = nn.Linear(d, d)
        self.to_v = nn.Linear(d, d)
        self.w_e = nn.Conv1d(cfg.num_events + cfg.num_classes, cfg.num_events, kernel_size=1)
        self.head = nn.Linear(d, 1)

    def fusion_input(self, state: torch.Tensor, z_c: torch.Tensor | None) -> torch.Tensor:
        """``[Z_e, pad(Z_c)]``, ``(B, events + classes, state_tokens)``."""
        z_e = self.queries @ self.to_k(state).transpose(1, 2) / math.sqrt(state.shape[-1])
        b, tokens = state.shape[0], state.shape[1]
        guide = state.new_zeros(b, self.cfg.num_classes, tokens)
        if z_c is not None and self.cfg.semantic_guidance:
            guide = F.pad(z_c, (0, tokens - z_c.shape[-1]))
        return torch.cat([z_e, guide], dim=1)

    def forward(self, state: torch.Tensor, z_c: torch.Tensor | None) -> torch.Tensor:
        """Event logits ``(B, events)`` (sigmoid gives the probabilities ``E``)."""
        attention = torch.softmax(self.w_e(self.fusion_input(state, z_c)), dim=-1)
        return self.head(attention @ self.to_v(state)).squeeze(-1)


class EgoDecoder(nn.Module):
    """Predicted ego tokens -> normalised (speed, dx, dy, dheading) relative to the current
    state."""

    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        d = cfg.d_model
        self.mlp = nn.Sequential(
            nn.Linear(cfg.ego_tokens * d, d), nn.GELU(), nn.Linear(d, len(EGO_TARGETS))
        )

    def forward(self, ego_tokens: torch.Tensor) -> torch.Tensor:
        return self.mlp(ego_tokens.flatten(1))
