"""Analytic floating-point operation counts of a planning decision (multiply-add = 2 FLOPs).

Counted: every matrix product of the encoder (patch embedding, ego MLP), the transformer
(projections, attention scores and mixing, feed-forward) over the history pass and the rollout,
the next-state head, and the decoders run while planning (segmentation logits ``Z_c``, events,
ego state). Not counted: element-wise work (norms, activations, softmax), which is small.
torch's own count of a ``laptop`` decision (``FlopCounterMode``) is within 5 % of it
(``tests/test_bench_plan.py``).
"""

from __future__ import annotations

from rawmpc_lit.models.config import WorldModelConfig


def _layer(cfg: WorldModelConfig, queries: int, keys: int) -> int:
    d, ff = cfg.d_model, cfg.ff_mult * cfg.d_model
    projections = queries * (4 * d * d + 2 * d * ff)
    attention = 2 * queries * keys * d
    return 2 * (projections + attention)


def decision_flops(cfg: WorldModelConfig, candidates: int, horizon: int) -> int:
    """FLOPs of one decision: encode ``history`` steps, roll ``candidates`` out ``horizon`` steps,
    decode every predicted state for the cost."""
    d, tb, h = cfg.d_model, cfg.block_tokens, cfg.history
    p, c = cfg.patch_size, cfg.bev_channels
    encoder = h * 2 * (cfg.visual_tokens * c * p * p * d + 6 * d + d * cfg.ego_tokens * d)
    history_tokens = (h - 1) * tb
    history = cfg.layers * _layer(cfg, history_tokens, history_tokens)
    keys = h * tb  # the context window: h - 1 cached blocks and the new one
    step = cfg.layers * _layer(cfg, candidates * tb, keys)
    step += 2 * candidates * cfg.state_tokens * d * d  # next-state head
    states = candidates * horizon
    seg = (
        2 * (4 * cfg.visual_tokens * d * d + 2 * cfg.num_classes * d * d) if cfg.seg_decoder else 0
    )
    events = 2 * (2 * cfg.state_tokens * d * d + cfg.num_events * cfg.state_tokens * d)
    ego = 2 * (cfg.ego_tokens * d * d + 4 * d)
    return encoder + history + horizon * step + states * (seg + events + ego)
