"""The action proposer: a conditional VAE distilled from the world model (paper Sec. 3.3).

Posterior ``q(z | A, s)``, conditional prior ``p(z | s)`` and decoder ``p(A | z, s)`` over a 32-d
latent; at test time the decoder turns prior samples into the N candidate sequences. Training
(Eq. 13-14): reconstruct the positive ``A+`` only, ``beta * KL(q+ || p^c)``, and an InfoNCE term
anchored on ``q+`` that pulls the prior towards it and pushes the negatives' posteriors away, with
Wasserstein-2 distances between the diagonal Gaussians. ``steer_scale`` (ours; 1 is the paper's:
the actions as they come) is the unit steer is read and scored in: the posterior reads, and the
reconstruction scores, steer / ``steer_scale``, i.e. Eq. 14's Gaussian likelihood has standard
deviation ``steer_scale`` for steer and 1 for the pedals.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from rawmpc_lit.models.config import WorldModelConfig
from rawmpc_lit.models.encoders import StateEncoder


@dataclass
class Gaussian:
    """A diagonal Gaussian ``N(mu, diag(sigma^2))`` over the last axis."""

    mu: torch.Tensor
    sigma: torch.Tensor

    def sample(self, generator: torch.Generator | None = None) -> torch.Tensor:
        noise = torch.randn(self.mu.shape, generator=generator, device=self.mu.device)
        return self.mu + self.sigma * noise


def wasserstein2(p: Gaussian, q: Gaussian, eps: float = 1e-8) -> torch.Tensor:
    """W2 between diagonal Gaussians: ``sqrt(||mu_p - mu_q||^2 + ||sigma_p - sigma_q||^2)``."""
    squared = (p.mu - q.mu).pow(2).sum(-1) + (p.sigma - q.sigma).pow(2).sum(-1)
    return torch.sqrt(squared + eps)


def kl_divergence(p: Gaussian, q: Gaussian) -> torch.Tensor:
    """``KL(p || q)`` between diagonal Gaussians, summed over the last axis."""
    ratio = (p.sigma / q.sigma).pow(2)
    return 0.5 * (ratio + ((q.mu - p.mu) / q.sigma).pow(2) - 1 - torch.log(ratio)).sum(-1)


def info_nce(positive: Gaussian, prior: Gaussian, negatives: Gaussian, tau: float) -> torch.Tensor:
    """Eq. 13 anchored on ``q+``: ``-log exp(l+) / (exp(l+) + sum_j exp(l-_j))`` with
    ``l+ = -W2(q+, p^c) / tau`` and ``l-_j = -W2(q+, q-_j) / tau``.

    ``positive``/``prior``: ``(B, z)``; ``negatives``: ``(B, K, z)``. Returns ``(B,)``.
    """
    anchor = Gaussian(positive.mu[:, None], positive.sigma[:, None])
    l_pos = -wasserstein2(positive, prior) / tau
    l_neg = -wasserstein2(anchor, negatives) / tau
    logits = torch.cat([l_pos[:, None], l_neg], dim=1)
    return -torch.log_softmax(logits, dim=1)[:, 0]


class ActionProposer(nn.Module):
    """cVAE over H-step action sequences, conditioned on the current observation."""

    def __init__(
        self,
        cfg: WorldModelConfig,
        horizon: int,
        latent: int = 32,
        hidden: int = 128,
        steer_scale: float = 1.0,
    ):
        super().__init__()
        if steer_scale <= 0:
            raise ValueError(f"steer_scale must be > 0, got {steer_scale}")
        self.horizon, self.latent = horizon, latent
        self.register_buffer("units", torch.tensor([1.0 / steer_scale, 1.0, 1.0]), persistent=False)
        self.state = StateEncoder(cfg)
        d = cfg.d_model
        self.context = nn.Sequential(nn.Linear(d, hidden), nn.GELU())
        self.posterior = nn.Sequential(
            nn.Linear(hidden + 3 * horizon, hidden), nn.GELU(), nn.Linear(hidden, 2 * latent)
        )
        self.prior = nn.Sequential(
            nn.Linear(hidden, hidden), nn.GELU(), nn.Linear(hidden, 2 * latent)
        )
        self.decoder = nn.Sequential(
            nn.Linear(hidden + latent, hidden), nn.GELU(), nn.Linear(hidden, 3 * horizon)
        )

    @staticmethod
    def _gaussian(params: torch.Tensor) -> Gaussian:
        mu, raw = params.chunk(2, dim=-1)
        return Gaussian(mu, F.softplus(raw) + 1e-3)

    def condition(self, bev: torch.Tensor, ego: torch.Tensor) -> torch.Tensor:
        """Context ``c(s)`` ``(B, hidden)`` of the current observation."""
        return self.context(self.state(bev, ego).mean(dim=1))

    def in_units(self, actions: torch.Tensor) -> torch.Tensor:
        """``actions`` ``(..., 3)`` with steer divided by ``steer_scale``."""
        return actions * self.units

    def encode(self, context: torch.Tensor, actions: torch.Tensor) -> Gaussian:
        """``q(z | A, s)`` for ``actions`` ``(B, ..., H, 3)`` (``context`` is broadcast), read
        in ``in_units``."""
        flat = self.in_units(actions).flatten(-2)
        return self._gaussian(self.posterior(torch.cat([_broadcast(context, flat), flat], dim=-1)))

    def conditional_prior(self, context: torch.Tensor) -> Gaussian:
        return self._gaussian(self.prior(context))

    def decode(self, context: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """``(B, ..., H, 3)`` action sequences in the action box (steer tanh, pedals sigmoid)."""
        raw = self.decoder(torch.cat([_broadcast(context, z), z], dim=-1))
        raw = raw.unflatten(-1, (self.horizon, 3))
        return torch.cat([torch.tanh(raw[..., :1]), torch.sigmoid(raw[..., 1:])], dim=-1)

    def propose(
        self,
        bev: torch.Tensor,
        ego: torch.Tensor,
        n: int,
        generator: torch.Generator | None = None,
        temperature: float = 1.0,
    ) -> torch.Tensor:
        """``n`` candidates ``(B, n, H, 3)`` decoded from prior samples; ``temperature`` scales
        the prior's standard deviation they are drawn with (1: the prior itself; 0: each is the
        prior's mean decoded)."""
        if temperature < 0:
            raise ValueError(f"temperature must be >= 0, got {temperature}")
        context = self.condition(bev, ego)
        prior = self.conditional_prior(context)
        expanded = Gaussian(
            prior.mu[:, None].expand(-1, n, -1),
            temperature * prior.sigma[:, None].expand(-1, n, -1),
        )
        return self.decode(context, expanded.sample(generator))


def _broadcast(context: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """``context`` ``(B, c)`` expanded to ``like``'s leading axes ``(B, ..., c)``."""
    shape = (context.shape[0], *([1] * (like.ndim - 2)), context.shape[-1])
    return context.reshape(shape).expand(*like.shape[:-1], -1)


RECONSTRUCTIONS = ("mean", "sum")


def check_reconstruction(reconstruction: str) -> None:
    """Raise unless ``reconstruction`` names one of ``RECONSTRUCTIONS`` (``proposer_losses``)."""
    if reconstruction not in RECONSTRUCTIONS:
        raise ValueError(f"reconstruction must be one of {RECONSTRUCTIONS}, got {reconstruction!r}")


def proposer_losses(
    model: ActionProposer,
    bev: torch.Tensor,
    ego: torch.Tensor,
    positive: torch.Tensor,
    negatives: torch.Tensor | None,
    beta: float,
    contrastive_weight: float,
    tau: float,
    reconstruction: str = "mean",
) -> dict[str, torch.Tensor]:
    """Eq. 14: ``E_q+[-log p(A+ | z, s)] + beta KL(q+ || p^c) + lambda L_c``.

    The reconstruction term, on the actions' ``model.in_units``: ``"sum"`` is the negative
    log-likelihood of a unit-variance Gaussian decoder up to a constant (half the squared error
    summed over the sequence's ``H x 3`` values); ``"mean"`` (ours, the default) averages the
    squared error instead, which weighs it 2 / (3 H) as much against the KL term, and the latent
    collapses. Negatives are encoded but never reconstructed. ``negatives=None`` (the "positive
    only" and "expert" supervisions of Table 6) drops the contrastive term.
    """
    check_reconstruction(reconstruction)
    context = model.condition(bev, ego)
    q_pos = model.encode(context, positive)
    prior = model.conditional_prior(context)
    error = model.in_units(model.decode(context, q_pos.sample()) - positive)
    squared = error.pow(2).flatten(1)
    reconstruction_loss = (
        squared.mean() if reconstruction == "mean" else 0.5 * squared.sum(1).mean()
    )
    kl = kl_divergence(q_pos, prior).mean()
    losses = {"reconstruction": reconstruction_loss, "kl": kl}
    total = reconstruction_loss + beta * kl
    if negatives is not None:
        contrastive = info_nce(q_pos, prior, model.encode(context, negatives), tau).mean()
        losses["contrastive"] = contrastive
        total = total + contrastive_weight * contrastive
    losses["total"] = total
    return losses
