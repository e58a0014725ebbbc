"""A block-causal transformer with a key/value cache (the world model's backbone, Eq. 2).

The sequence is a run of time-step *blocks* (the state tokens and the action tokens of one step).
A token sees every token of its own block and of the ``context - 1`` blocks before it (the world
model conditions on the last ``context`` steps). Rolling out one more step appends one block: its
queries attend to the cached keys/values of the blocks before, so the history is never
recomputed, and the cache keeps only the blocks the next step may still see. A history cached
once (batch ``B``) is repeated to serve ``B * N`` candidate rollouts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
import torch.nn.functional as F
from torch import nn


@dataclass
class KVCache:
    """Per-layer keys and values, ``(batch, tokens, heads, head_dim)`` each (token-major, so that
    appending a block is one contiguous copy)."""

    keys: list[torch.Tensor] = field(default_factory=list)
    values: list[torch.Tensor] = field(default_factory=list)

    @property
    def length(self) -> int:
        return self.keys[0].shape[1] if self.keys else 0

    def last(self, tokens: int) -> KVCache:
        """Only the last ``tokens`` positions."""
        return KVCache([k[:, -tokens:] for k in self.keys], [v[:, -tokens:] for v in self.values])

    def repeat(self, times: int) -> KVCache:
        """Each batch row repeated ``times`` times (row-major: row b -> rows b*times .. )."""
        return KVCache(
            [k.repeat_interleave(times, dim=0) for k in self.keys],
            [v.repeat_interleave(times, dim=0) for v in self.values],
        )


class Block(nn.Module):
    def __init__(self, d_model: int, heads: int, ff_mult: int) -> None:
        super().__init__()
        self.heads = heads
        self.norm1 = nn.LayerNorm(d_model)
        self.qkv = nn.Linear(d_model, 3 * d_model)
        self.out = nn.Linear(d_model, d_model)
        self.norm2 = nn.LayerNorm(d_model)
        self.ff = nn.Sequential(
            nn.Linear(d_model, ff_mult * d_model), nn.GELU(), nn.Linear(ff_mult * d_model, d_model)
        )

    def forward(
        self,
        x: torch.Tensor,
        past: tuple[torch.Tensor, torch.Tensor] | None,
        mask: torch.Tensor | None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        b, t, d = x.shape
        q, k, v = self.qkv(self.norm1(x)).view(b, t, 3, self.heads, d // self.heads).unbind(2)
        if past is not None:
            k = torch.cat([past[0], k], dim=1)
            v = torch.cat([past[1], v], dim=1)
        attended = F.scaled_dot_product_attention(
            q.transpose(1, 2), k.transpose(1, 2), v.transpose(1, 2), attn_mask=mask
        )
        x = x + self.out(attended.transpose(1, 2).reshape(b, t, d))
        x = x + self.ff(self.norm2(x))
        return x, (k, v)


class BlockCausalTransformer(nn.Module):
    def __init__(
        self, d_model: int, layers: int, heads: int, ff_mult: int, block_tokens: int, context: int
    ) -> None:
        super().__init__()
        self.blocks = nn.ModuleList(Block(d_model, heads, ff_mult) for _ in range(layers))
        self.norm = nn.LayerNorm(d_model)
        self.block_tokens = block_tokens
        self.context = context

    def forward(
        self, x: torch.Tensor, cache: KVCache | None = None
    ) -> tuple[torch.Tensor, KVCache]:
        """Run whole blocks ``x`` (``(batch, blocks * block_tokens, d)``) after the cached ones;
        return the outputs and the cache for the next call (its last ``context - 1`` blocks)."""
        if x.shape[1] % self.block_tokens:
            raise ValueError(f"{x.shape[1]} tokens are not whole blocks of {self.block_tokens}")
        past = cache.length if cache else 0
        mask = None
        if x.shape[1] > self.block_tokens:
            mask = block_causal_mask(x.shape[1], self.block_tokens, past, self.context, x.device)
        new = KVCache()
        for i, block in enumerate(self.blocks):
            past = (cache.keys[i], cache.values[i]) if cache and cache.keys else None
            x, (k, v) = block(x, past, mask)
            new.keys.append(k)
            new.values.append(v)
        return self.norm(x), new.last((self.context - 1) * self.block_tokens)


def block_causal_mask(
    tokens: int, block: int, past: int, context: int, device: torch.device
) -> torch.Tensor:
    """Boolean ``(tokens, past + tokens)``: a query sees the keys of its own block and of the
    ``context - 1`` blocks before it (cached ones included)."""
    q_block = torch.arange(tokens, device=device) // block + past // block
    k_block = torch.arange(past + tokens, device=device) // block
    delta = q_block[:, None] - k_block[None, :]
    return (delta >= 0) & (delta < context)
