"""The RaWMPC world model (paper Sec. 3.1, Eq. 2-4 and 7-9).

Each time step is a block of tokens: the state ``s = (i, m)`` (visual and ego tokens) and the
action tokens ``a``. A block-causal transformer reads ``[s_{t-4}, a_{t-4}], ..., [s_t, a_t]`` and
its outputs at the state positions of the last block are the next state ``s_{t+1}``; rolling out,
each predicted state is fed back with the next action (Eq. 2). The history is encoded once and
cached; ``N`` candidate sequences then roll out as one batch.

Collapse: trained only on its latent MSE, the model could map every observation to one constant
token set and predict it perfectly. Two things stop that here. The targets of ``L_world`` come
from an EMA copy of the encoder under stop-gradient (BYOL-style), so the online encoder cannot
move its own targets; and every decoder (segmentation, events, ego state) is trained on the
*predicted* states, so those must carry the scene, which only an informative encoder allows.
Under ``decode_observed`` the decoders are also trained on the encoded observed current state,
so the encoder learns from the frames themselves what they need.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rawmpc_lit.models.config import WorldModelConfig
from rawmpc_lit.models.decoders import EgoDecoder, EventDecoder, SegmentationDecoder
from rawmpc_lit.models.encoders import ActionEncoder, StateEncoder
from rawmpc_lit.models.transformer import BlockCausalTransformer, KVCache

RESIDUAL_INIT_SCALE = 0.01
"""Under ``residual_dynamics``, the next-state projection's initial weights are scaled by this:
each step's change starts near zero (not at zero, so every parameter gets a gradient at once)."""


@dataclass
class Decoded:
    """Decoder outputs for a batch of states."""

    event_logits: torch.Tensor
    """``(..., events)``"""
    ego: torch.Tensor
    """``(..., 4)`` normalised (speed, dx, dy, dheading) relative to the current state."""
    z_c: torch.Tensor | None
    """``(..., classes, visual_tokens)`` semantic attention logits."""
    seg_logits: torch.Tensor | None
    """``(..., classes, H, W)``"""
    fusion_input: torch.Tensor | None = None

    def steps(self, index: slice) -> Decoded:
        """The outputs of the steps ``index`` of a ``(B, T, ...)`` batch of decoded sequences."""
        fields = (self.event_logits, self.ego, self.z_c, self.seg_logits, self.fusion_input)
        return Decoded(*(None if x is None else x[:, index] for x in fields))


@dataclass
class Prediction:
    """A decoded rollout of ``N`` candidates over ``H`` steps, ``(B, N, H, ...)``."""

    events: torch.Tensor
    """Event probabilities ``E`` in [0, 1]."""
    displacement: torch.Tensor
    """Predicted ego position relative to the current one, in the current ego frame [m]."""
    speed: torch.Tensor
    heading_change: torch.Tensor
    seg_logits: torch.Tensor | None = None


def ego_frame_targets(
    ego_now: torch.Tensor, ego_future: torch.Tensor, scales: tuple[float, ...] | None = None
) -> torch.Tensor:
    """(speed, dx, dy, dheading) of future ego vectors relative to the current one, divided by
    ``scales`` (``WorldModelConfig.ego_target_scales``; ``None``: in m/s, m and rad).

    ``ego_now`` ``(B, 7)``, ``ego_future`` ``(B, H, 7)`` (the env's ego vectors: x, y, heading in
    the route frame); displacements are rotated into the current ego frame (forward, right).
    """
    heading = ego_now[:, None, 3]
    delta = ego_future[..., 1:3] - ego_now[:, None, 1:3]
    c, s = torch.cos(heading), torch.sin(heading)
    dx = delta[..., 0] * c + delta[..., 1] * s
    dy = -delta[..., 0] * s + delta[..., 1] * c
    dh = torch.atan2(
        torch.sin(ego_future[..., 3] - heading), torch.cos(ego_future[..., 3] - heading)
    )
    out = torch.stack([ego_future[..., 0], dx, dy, dh], dim=-1)
    return out if scales is None else out / out.new_tensor(scales)


class WorldModel(nn.Module):
    def __init__(self, cfg: WorldModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        d = cfg.d_model
        self.encoder = StateEncoder(cfg)
        self.target_encoder = copy.deepcopy(self.encoder).requires_grad_(False)
        self.action_encoder = ActionEncoder(cfg)
        self.block_embedding = nn.Parameter(torch.randn(cfg.block_tokens, d) * 0.02)
        self.time_embedding = nn.Parameter(torch.randn(cfg.history - 1 + cfg.max_horizon, d) * 0.02)
        self.transformer = BlockCausalTransformer(
            d, cfg.layers, cfg.heads, cfg.ff_mult, cfg.block_tokens, cfg.history
        )
        self.next_state = nn.Linear(d, d)
        if cfg.residual_dynamics:  # the untrained rollout about holds the current state
            with torch.no_grad():
                self.next_state.weight.mul_(RESIDUAL_INIT_SCALE)
                self.next_state.bias.zero_()
        self.seg_decoder = SegmentationDecoder(cfg) if cfg.seg_decoder else None
        self.event_decoder = EventDecoder(cfg)
        self.ego_decoder = EgoDecoder(cfg)
        # Added to the event logits of ``predict`` (zero: as decoded). Not saved with the weights:
        # whoever loads the model to plan with sets it (``WorldModelModule.calibrate_events``).
        self.register_buffer("event_logit_shift", torch.zeros(cfg.num_events), persistent=False)

    # -- the target encoder ----------------------------------------------------------------
    @torch.no_grad()
    def update_target(self) -> None:
        """EMA step of the target encoder towards the online one."""
        decay = self.cfg.ema_decay
        for target, online in zip(
            self.target_encoder.parameters(), self.encoder.parameters(), strict=True
        ):
            target.lerp_(online, 1.0 - decay)

    # -- rollout ---------------------------------------------------------------------------
    def _blocks(self, states: torch.Tensor, actions: torch.Tensor, first_time: int) -> torch.Tensor:
        """``(B, T, S, d)`` states and ``(B, T, 3)`` actions -> ``(B, T * block_tokens, d)``."""
        tokens = torch.cat([states, self.action_encoder(actions)], dim=2) + self.block_embedding
        times = self.time_embedding[first_time : first_time + states.shape[1]]
        tokens = tokens + times[None, :, None, :]
        return tokens.flatten(1, 2)

    def encode_history(
        self, bev: torch.Tensor, ego: torch.Tensor, actions: torch.Tensor
    ) -> tuple[KVCache | None, torch.Tensor]:
        """Observed steps ``bev`` ``(B, h, C, H, W)``, ``ego`` ``(B, h, 7)`` and the ``h - 1``
        actions executed between them -> the cache of the first ``h - 1`` blocks and the current
        state tokens ``(B, S, d)``."""
        states = self.encoder(bev, ego)
        if states.shape[1] == 1:
            return None, states[:, 0]
        blocks = self._blocks(states[:, :-1], actions, 0)
        _, cache = self.transformer(blocks)
        return cache, states[:, -1]

    def rollout(
        self, cache: KVCache | None, state: torch.Tensor, actions: torch.Tensor
    ) -> torch.Tensor:
        """Roll ``N`` candidates ``actions`` ``(B, N, H, 3)`` out from ``state`` ``(B, S, d)``
        after the cached history; returns the predicted states ``(B, N, H, S, d)``."""
        b, n, horizon, _ = actions.shape
        if horizon > self.cfg.max_horizon:
            raise ValueError(f"horizon {horizon} exceeds max_horizon {self.cfg.max_horizon}")
        first = cache.length // self.cfg.block_tokens if cache is not None else 0
        cache = cache.repeat(n) if cache is not None else None
        current = state.repeat_interleave(n, dim=0)
        # Everything but the predicted state tokens is known up front: embed it once.
        s_tok = self.cfg.state_tokens
        times = self.time_embedding[first : first + horizon, None]  # (H, 1, d)
        state_bias = self.block_embedding[:s_tok] + times  # (H, S, d)
        action_tokens = self.action_encoder(actions.reshape(b * n, horizon, 3))
        action_tokens = action_tokens + self.block_embedding[s_tok:] + times
        states = []
        for k in range(horizon):
            block = torch.cat([current + state_bias[k], action_tokens[:, k]], dim=1)
            out, cache = self.transformer(block, cache)
            current = self._next(current, out[:, :s_tok])
            states.append(current)
        return torch.stack(states, dim=1).reshape(b, n, horizon, *state.shape[1:])

    def imagine_step(
        self, cache: KVCache | None, state: torch.Tensor, action: torch.Tensor, time: int
    ) -> tuple[torch.Tensor, KVCache]:
        """One iteration of ``rollout``'s loop, for a policy that picks each action from the state
        it is in: ``state`` ``(B, S, d)`` and the ``action`` ``(B, 3)`` taken in it -> the next
        state ``(B, S, d)`` and the cache for the step after. ``time`` indexes the time embedding:
        the number of history blocks cached when the rollout began, plus the step."""
        if not 0 <= time < self.time_embedding.shape[0]:
            raise ValueError(f"time {time} is outside the {self.time_embedding.shape[0]} steps")
        s_tok = self.cfg.state_tokens
        t = self.time_embedding[time]
        block = torch.cat(
            [
                state + (self.block_embedding[:s_tok] + t),
                self.action_encoder(action) + self.block_embedding[s_tok:] + t,
            ],
            dim=1,
        )
        out, cache = self.transformer(block, cache)
        return self._next(state, out[:, :s_tok]), cache

    def _next(self, state: torch.Tensor, out: torch.Tensor) -> torch.Tensor:
        """The next state from the transformer's outputs ``out`` at the current ``state``'s
        positions: their projection, added to ``state`` under ``residual_dynamics``."""
        step = self.next_state(out)
        return state + step if self.cfg.residual_dynamics else step

    # -- decoding --------------------------------------------------------------------------
    def decode(self, states: torch.Tensor, masks: bool = True, explain: bool = False) -> Decoded:
        """Decode states ``(..., S, d)``; ``masks`` adds segmentation masks, ``explain`` the
        event decoder's fused input."""
        lead = states.shape[:-2]
        flat = states.reshape(-1, *states.shape[-2:])
        visual = flat[:, : self.cfg.visual_tokens]
        z_c = seg = None
        if self.seg_decoder is not None:
            z_c, seg = self.seg_decoder(visual, masks=masks)
        events = self.event_decoder(flat, z_c)
        ego = self.ego_decoder(flat[:, self.cfg.visual_tokens :])
        fusion = self.event_decoder.fusion_input(flat, z_c) if explain else None

        def shape(x: torch.Tensor | None) -> torch.Tensor | None:
            return None if x is None else x.reshape(*lead, *x.shape[1:])

        return Decoded(shape(events), shape(ego), shape(z_c), shape(seg), shape(fusion))

    def predict(
        self,
        bev: torch.Tensor,
        ego: torch.Tensor,
        past_actions: torch.Tensor,
        candidates: torch.Tensor,
        masks: bool = False,
    ) -> Prediction:
        """Decoded rollouts of ``candidates`` ``(B, N, H, 3)`` from an observed history; the event
        probabilities are the sigmoid of the logits plus ``event_logit_shift``."""
        cache, state = self.encode_history(bev, ego, past_actions)
        decoded = self.decode(self.rollout(cache, state, candidates), masks=masks)
        ego_out = decoded.ego * decoded.ego.new_tensor(self.cfg.ego_target_scales)
        return Prediction(
            events=torch.sigmoid(decoded.event_logits + self.event_logit_shift),
            displacement=ego_out[..., 1:3],
            speed=ego_out[..., 0],
            heading_change=ego_out[..., 3],
            seg_logits=decoded.seg_logits,
        )


# -- losses (Eq. 7-9) ------------------------------------------------------------------------
def focal_loss(logits: torch.Tensor, target: torch.Tensor, gamma: float = 2.0) -> torch.Tensor:
    """Sigmoid focal loss on per-class binary masks."""
    bce = F.binary_cross_entropy_with_logits(logits, target, reduction="none")
    p = torch.sigmoid(logits)
    p_t = p * target + (1 - p) * (1 - target)
    return ((1 - p_t) ** gamma * bce).mean()


def dice_loss(logits: torch.Tensor, target: torch.Tensor, eps: float = 1.0) -> torch.Tensor:
    """1 - Dice of each class mask, averaged over classes present in the target or predicted."""
    p = torch.sigmoid(logits).flatten(2)
    t = target.flatten(2)
    dice = (2 * (p * t).sum(-1) + eps) / (p.sum(-1) + t.sum(-1) + eps)
    return (1 - dice).mean()


def class_balanced_weights(counts: torch.Tensor) -> torch.Tensor:
    """Per-class weights of a cross-entropy from each class's count of labelled cells
    ``(classes,)``: the inverse square root of its share of the cells (0 for a class with none)."""
    counts = counts.float()
    return torch.where(counts > 0, (counts.sum() / counts.clamp(min=1)).sqrt(), 0.0)


def segmentation_loss(
    logits: torch.Tensor, seg: torch.Tensor, class_balance: bool = False
) -> dict[str, torch.Tensor]:
    """Eq. 8, ``L_seg = L_cls + L_focal + L_dice``; logits ``(B, C, H, W)``, labels
    ``(B, H, W)``. ``class_balance`` weighs the cells of ``L_cls`` (a per-cell cross-entropy) by
    ``class_balanced_weights`` of the batch's labels."""
    labels = seg.long()
    one_hot = F.one_hot(labels, logits.shape[1]).permute(0, 3, 1, 2).float()
    weight = class_balanced_weights(one_hot.sum(dim=(0, 2, 3))) if class_balance else None
    return {
        "seg_ce": F.cross_entropy(logits, labels, weight=weight),
        "seg_focal": focal_loss(logits, one_hot),
        "seg_dice": dice_loss(logits, one_hot),
    }


def _masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of ``values`` ``(B, H, ...)`` over the steps where ``mask`` ``(B, H)`` is set."""
    per_step = values.flatten(2).mean(-1) if values.ndim > 2 else values
    return (per_step * mask).sum() / mask.sum().clamp(min=1)


def balanced_event_weights(
    positives: torch.Tensor, steps: torch.Tensor, max_weight: float
) -> torch.Tensor:
    """Class-balanced BCE weight of each event type's positive steps: its negatives over its
    positives among the ``steps`` counted so far (a type without positives: its negatives),
    clipped to ``[1, max_weight]``."""
    if max_weight < 1:
        raise ValueError(f"max_weight must be >= 1, got {max_weight}")
    return ((steps - positives) / positives.clamp(min=1)).clamp(1.0, max_weight)


def world_model_losses(
    model: WorldModel,
    batch: dict[str, torch.Tensor],
    event_pos_weight: torch.Tensor | None = None,
) -> tuple[dict[str, torch.Tensor], Decoded]:
    """Eq. 7-9 on a batch of windows: ``h`` observed steps then ``H`` future steps.

    ``batch``: ``bev`` ``(B, h+H, C, H, W)``, ``seg`` ``(B, h+H, H, W)``, ``ego`` ``(B, h+H, 7)``,
    ``events`` ``(B, h+H, events)`` (what happened on the way into each step), ``actions``
    ``(B, h+H-1, 3)`` (executed after each step) and optionally ``mask`` ``(B, h+H)``, the steps
    that belong to the window's episode (future steps past its end are left out of every loss).
    The rollout uses the executed actions. ``event_pos_weight`` ``(events,)`` weighs the positive
    steps of L_event's BCE (``None``: the paper's plain BCE). Under ``decode_observed`` the ego,
    event and segmentation losses also cover the observed current step ``h - 1``. Returns the
    loss terms (``total`` is Eq. 7's sum) and the decoded predicted states (only those).
    """
    h = model.cfg.history
    horizon = batch["bev"].shape[1] - h
    mask = batch.get("mask")
    if mask is None:
        mask = torch.ones(batch["bev"].shape[:2], dtype=torch.bool, device=batch["bev"].device)
    cache, state = model.encode_history(
        batch["bev"][:, :h], batch["ego"][:, :h], batch["actions"][:, : h - 1]
    )
    predicted = model.rollout(cache, state, batch["actions"][:, None, h - 1 : h - 1 + horizon])[
        :, 0
    ]
    with torch.no_grad():
        target = model.target_encoder(batch["bev"][:, h:], batch["ego"][:, h:])
    # The decoded steps: the predicted ones, after the observed current one if it is decoded too.
    first = h - 1 if model.cfg.decode_observed else h
    states = torch.cat([state[:, None], predicted], dim=1) if first < h else predicted
    decoded = model.decode(states, masks=model.seg_decoder is not None)
    valid = mask[:, first:].float()
    ego_target = ego_frame_targets(
        batch["ego"][:, h - 1], batch["ego"][:, first:], model.cfg.ego_target_scales
    )
    event_bce = F.binary_cross_entropy_with_logits(
        decoded.event_logits,
        batch["events"][:, first:],
        reduction="none",
        pos_weight=event_pos_weight,
    )
    losses = {
        "world": _masked_mean((predicted - target).pow(2), mask[:, h:].float()),
        "ego": _masked_mean((decoded.ego - ego_target).pow(2), valid),
        "event": _masked_mean(event_bce, valid),
    }
    if decoded.seg_logits is not None:
        steps = valid.flatten().bool()
        seg = segmentation_loss(
            decoded.seg_logits.flatten(0, 1)[steps],
            batch["seg"][:, first:].flatten(0, 1)[steps],
            model.cfg.seg_class_balance,
        )
        losses.update(seg)
        losses["seg"] = seg["seg_ce"] + seg["seg_focal"] + seg["seg_dice"]
    losses["total"] = losses["world"] + losses["ego"] + losses["event"] + losses.get("seg", 0.0)
    return losses, decoded.steps(slice(h - first, None))
