"""The proposer's distances and losses: W2 closed form, KL, InfoNCE on a toy problem, the cVAE."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE, preset

from rawmpc_lit.models.proposer import (
    ActionProposer,
    Gaussian,
    info_nce,
    kl_divergence,
    proposer_losses,
    wasserstein2,
)


def test_w2_between_diagonal_gaussians_matches_the_closed_form() -> None:
    p = Gaussian(torch.tensor([1.0, 2.0, 0.0]), torch.tensor([0.5, 1.0, 2.0]))
    q = Gaussian(torch.tensor([-1.0, 2.0, 3.0]), torch.tensor([1.5, 1.0, 0.5]))
    # ||mu||^2 = 4 + 0 + 9 = 13, ||sigma||^2 = 1 + 0 + 2.25 = 3.25
    assert wasserstein2(p, q).item() == pytest.approx(np.sqrt(16.25), rel=1e-6)
    assert wasserstein2(p, p).item() == pytest.approx(0.0, abs=1e-3)
    # Symmetric, and for equal sigmas the distance between the means.
    assert wasserstein2(q, p).item() == pytest.approx(wasserstein2(p, q).item())
    same_sigma = Gaussian(torch.tensor([4.0, 6.0, 0.0]), p.sigma)
    assert wasserstein2(p, same_sigma).item() == pytest.approx(5.0, rel=1e-6)


def test_kl_matches_the_closed_form_and_is_zero_on_itself() -> None:
    p = Gaussian(torch.tensor([0.0]), torch.tensor([1.0]))
    q = Gaussian(torch.tensor([1.0]), torch.tensor([2.0]))
    by_hand = np.log(2.0) + (1.0 + 1.0) / (2 * 4.0) - 0.5
    assert kl_divergence(p, q).item() == pytest.approx(by_hand, rel=1e-6)
    assert kl_divergence(q, q).item() == pytest.approx(0.0, abs=1e-7)


def test_info_nce_value_and_that_it_falls_on_separable_positives() -> None:
    z = 2
    positive = Gaussian(torch.zeros(1, z), torch.ones(1, z))
    prior = Gaussian(torch.tensor([[3.0, 4.0]]), torch.ones(1, z))  # W2 = 5
    negatives = Gaussian(
        torch.tensor([[[0.0, 1.0], [6.0, 8.0]]]), torch.ones(1, 2, z)
    )  # W2 = 1, 10
    tau = 0.5
    logits = torch.tensor([-5.0, -1.0, -10.0]) / tau
    expected = -torch.log_softmax(logits, 0)[0]
    assert info_nce(positive, prior, negatives, tau).item() == pytest.approx(
        expected.item(), rel=1e-4
    )

    # Toy problem: learn a prior mean for each of 8 anchors whose negatives sit elsewhere.
    torch.manual_seed(0)
    anchors = Gaussian(torch.randn(8, z) * 3, torch.full((8, z), 0.5))
    negs = Gaussian(anchors.mu[:, None] + torch.randn(8, 5, z) * 2, torch.full((8, 5, z), 0.5))
    prior_mu = torch.zeros(8, z, requires_grad=True)
    optimizer = torch.optim.Adam([prior_mu], lr=0.1)
    first = None
    for _ in range(200):
        loss = info_nce(anchors, Gaussian(prior_mu, torch.full((8, z), 0.5)), negs, tau=0.3).mean()
        first = float(loss.detach()) if first is None else first
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert float(loss) < 0.05 * first
    assert torch.linalg.vector_norm(prior_mu - anchors.mu, dim=1).max() < 0.2


def test_proposer_shapes_and_action_box() -> None:
    torch.manual_seed(0)
    proposer = ActionProposer(preset("smoke"), horizon=6)
    bev, ego = torch.rand(2, *BEV_SHAPE), torch.randn(2, 7)
    plans = proposer.propose(bev, ego, n=10)
    assert plans.shape == (2, 10, 6, 3)
    assert (plans[..., 0].abs() <= 1).all() and (
        (plans[..., 1:] >= 0) & (plans[..., 1:] <= 1)
    ).all()


def test_the_proposal_temperature_scales_how_far_the_proposals_spread() -> None:
    torch.manual_seed(0)
    proposer = ActionProposer(preset("smoke"), horizon=6).eval()
    bev, ego = torch.rand(1, *BEV_SHAPE), torch.randn(1, 7)

    def spread(temperature: float) -> float:
        generator = torch.Generator().manual_seed(0)
        plans = proposer.propose(bev, ego, 50, generator, temperature=temperature)
        return float(plans.std(dim=1).mean())

    assert spread(0.0) == 0.0  # all at the prior's mean: one sequence
    assert spread(0.5) < spread(1.0) < spread(3.0)
    with torch.inference_mode():
        context = proposer.condition(bev, ego)
        mean = proposer.decode(context, proposer.conditional_prior(context).mu[:, None])
    torch.testing.assert_close(
        proposer.propose(bev, ego, 3, temperature=0.0), mean.expand(-1, 3, -1, -1)
    )
    with pytest.raises(ValueError, match="temperature must be >= 0"):
        proposer.propose(bev, ego, 2, temperature=-1.0)


@pytest.mark.parametrize("with_negatives", [True, False])
def test_proposer_losses_train_every_part(with_negatives: bool) -> None:
    torch.manual_seed(0)
    proposer = ActionProposer(preset("smoke"), horizon=4)
    bev, ego = torch.rand(3, *BEV_SHAPE), torch.randn(3, 7)
    positive = torch.rand(3, 4, 3)
    negatives = torch.rand(3, 5, 4, 3) if with_negatives else None
    losses = proposer_losses(
        proposer, bev, ego, positive, negatives, beta=0.1, contrastive_weight=0.1, tau=0.3
    )
    assert ("contrastive" in losses) == with_negatives
    losses["total"].backward()
    starved = [
        n for n, p in proposer.named_parameters() if p.grad is None or not p.grad.abs().sum() > 0
    ]
    assert not starved


def test_the_reconstruction_is_the_mean_squared_error_over_the_sequence() -> None:
    """A decoder with zero weights decodes every z to steer 0 and pedals 0.5 (tanh 0,
    sigmoid 0): against an all-zero A+ the error is (0 + 0.25 + 0.25) / 3 per value."""
    proposer = ActionProposer(preset("smoke"), horizon=4)
    for weight in proposer.decoder.parameters():
        torch.nn.init.zeros_(weight)
    bev, ego = torch.rand(2, *BEV_SHAPE), torch.randn(2, 7)
    losses = proposer_losses(proposer, bev, ego, torch.zeros(2, 4, 3), None, 0.1, 0.1, 0.3)
    assert losses["reconstruction"].item() == pytest.approx(0.5 / 3)
    assert losses["total"].item() == pytest.approx(0.5 / 3 + 0.1 * losses["kl"].item())


def test_the_summed_reconstruction_is_the_unit_gaussian_nll() -> None:
    """The same zero decoder: each of the 4 x 3 values misses by 0, 0.5 or 0.5, so half the
    summed squared error is 0.5 * 4 * 0.5 = 1.0 per sequence."""
    proposer = ActionProposer(preset("smoke"), horizon=4)
    for weight in proposer.decoder.parameters():
        torch.nn.init.zeros_(weight)
    bev, ego = torch.rand(2, *BEV_SHAPE), torch.randn(2, 7)
    losses = proposer_losses(
        proposer, bev, ego, torch.zeros(2, 4, 3), None, 0.1, 0.1, 0.3, reconstruction="sum"
    )
    assert losses["reconstruction"].item() == pytest.approx(1.0)
    with pytest.raises(ValueError, match="reconstruction must be one of"):
        proposer_losses(proposer, bev, ego, torch.zeros(2, 4, 3), None, 0.1, 0.1, 0.3, "max")


def test_steer_scale_is_the_unit_steer_is_read_and_scored_in() -> None:
    """The zero decoder decodes steer 0 and pedals 0.5. Against an A+ of steer 0.05 and pedals
    0.5 only steer misses: by 0.05 as it comes (0.0025 / 3 per value), by 1 at steer_scale 0.05
    (1 / 3). The posterior of a copy at steer_scale 0.05 reads A as the original reads A with
    steer times 20."""
    torch.manual_seed(0)
    plain = ActionProposer(preset("smoke"), horizon=4)
    scaled = ActionProposer(preset("smoke"), horizon=4, steer_scale=0.05)
    scaled.load_state_dict(plain.state_dict())
    for weight in [*plain.decoder.parameters(), *scaled.decoder.parameters()]:
        torch.nn.init.zeros_(weight)
    bev, ego = torch.rand(2, *BEV_SHAPE), torch.randn(2, 7)
    positive = torch.tensor([0.05, 0.5, 0.5]).repeat(2, 4, 1)
    for proposer, expected in [(plain, 0.0025 / 3), (scaled, 1 / 3)]:
        losses = proposer_losses(proposer, bev, ego, positive, None, 0.1, 0.1, 0.3)
        assert losses["reconstruction"].item() == pytest.approx(expected, rel=1e-5)
    actions = torch.rand(2, 4, 3) * torch.tensor([0.1, 1.0, 1.0])
    context = plain.condition(bev, ego)
    read_scaled = scaled.encode(context, actions)
    read_plain = plain.encode(context, actions * torch.tensor([20.0, 1.0, 1.0]))
    torch.testing.assert_close(read_scaled.mu, read_plain.mu)
    torch.testing.assert_close(read_scaled.sigma, read_plain.sigma)
    with pytest.raises(ValueError, match="steer_scale must be > 0"):
        ActionProposer(preset("smoke"), horizon=4, steer_scale=0.0)


def test_proposer_learns_to_propose_the_positive() -> None:
    torch.manual_seed(0)
    proposer = ActionProposer(preset("smoke"), horizon=4)
    bev, ego = torch.rand(4, *BEV_SHAPE), torch.randn(4, 7)
    positive = torch.tensor([[0.2, 0.6, 0.0]]).repeat(4, 4, 1)
    negatives = torch.tensor([[0.0, 0.0, 1.0]]).repeat(4, 5, 4, 1) + 0.05 * torch.randn(4, 5, 4, 3)
    optimizer = torch.optim.Adam(proposer.parameters(), lr=3e-3)
    for _ in range(300):
        losses = proposer_losses(proposer, bev, ego, positive, negatives.clamp(0, 1), 0.1, 0.1, 0.3)
        optimizer.zero_grad()
        losses["total"].backward()
        optimizer.step()
    with torch.no_grad():
        plans = proposer.propose(bev, ego, n=20, generator=torch.Generator().manual_seed(0))
    assert (plans - positive[:, None]).abs().mean() < 0.1
