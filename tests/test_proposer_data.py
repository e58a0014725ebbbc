"""The proposer's training set: the labelled states as the fit reads them (positives, negatives,
held-out states); and a proposer trained on them that proposes per state what its labels say."""

from __future__ import annotations

import lightning as L
import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE, WEIGHTS, buffer, world_model

from rawmpc_lit.lit.labelling import label_states
from rawmpc_lit.lit.proposer_data import LabelledBatches, ProposerDataModule, training_labels
from rawmpc_lit.lit.proposer_module import ProposerModule


def labelled(states: int = 8, num_samples: int = 6) -> dict[str, torch.Tensor]:
    """``label_states``' labels of ``buffer()`` at horizon 3."""
    return label_states(world_model(), WEIGHTS, buffer(), states, 3, num_samples=num_samples,
                        progress=False)  # fmt: skip


def test_the_fit_reads_the_cheapest_plans_as_positives_and_the_costliest_as_negatives() -> None:
    data, labels = buffer(), labelled(20)
    plans, frame = labels["plans"], labels["frame"].numpy()
    fit = training_labels(labels, data, positives=2, negatives=3)
    assert set(fit) == {"bev", "ego", "positives", "negatives"}
    torch.testing.assert_close(fit["positives"], plans[:, :2])  # A+ first
    torch.testing.assert_close(fit["negatives"], plans[:, 3:])
    assert fit["bev"].dtype == torch.float16 and fit["bev"].shape == (20, *BEV_SHAPE)
    np.testing.assert_array_equal(fit["bev"].numpy(), data.bev[frame])
    np.testing.assert_array_equal(fit["ego"].numpy(), data.ego[frame])
    single = training_labels(labels, data, "positive_only", negatives=5)
    assert set(single) == {"bev", "ego", "positives"}  # no negatives, whatever their number
    torch.testing.assert_close(single["positives"], plans[:, :1])  # the paper's: A+ alone
    expert = label_states(world_model(), WEIGHTS, data, 10, 3, "expert", progress=False)
    served = training_labels(expert, data, "expert", positives=3)
    assert set(served) == {"bev", "ego", "positives"}
    torch.testing.assert_close(served["positives"], expert["plans"])  # its one executed plan


def test_the_fit_refuses_labels_it_cannot_take() -> None:
    labels, data = labelled(4), buffer()
    with pytest.raises(ValueError, match="positives"):
        training_labels(labels, data, positives=2, negatives=5)  # 7 of 6 plans
    with pytest.raises(ValueError, match="positives"):
        training_labels(labels, data, positives=0)
    with pytest.raises(ValueError, match="positive_only"):
        training_labels(labels, data, negatives=0)
    with pytest.raises(ValueError, match="supervision"):
        training_labels(labels, data, "teacher")


def test_held_out_states_are_the_validation_batch_and_never_a_training_one() -> None:
    labels, data = labelled(8), buffer()
    module = ProposerDataModule(labels, data, steps=5, batch_size=4, val_share=0.25)
    batches = list(module.train_dataloader())
    assert len(batches) == 5 and all(b["positive"].shape == (4, 3, 3) for b in batches)
    assert all(b["negatives"].shape == (4, 5, 3, 3) for b in batches)
    (held_out,) = list(module.val_dataloader())  # the last quarter of the states
    torch.testing.assert_close(held_out["ego"], module.labels["ego"][6:])
    trained = torch.cat([b["ego"] for b in batches])
    assert not (trained[:, None] == held_out["ego"][None]).all(-1).any()
    with pytest.raises(ValueError, match="val_share"):
        ProposerDataModule(labels, data, 5, 4, val_share=1.0)
    two = {key: value[:2] for key, value in labels.items()}
    extremes = (ProposerDataModule(two, data, 5, 4, val_share=v) for v in (0.01, 0.99))
    assert [m.validation for m in extremes] == [1, 1]  # one state each way, at least


def test_batches_are_drawn_from_the_labelled_states() -> None:
    labels = {"positives": torch.arange(6.0)[:, None, None], "ego": -torch.arange(6.0)[:, None]}
    batches = list(LabelledBatches(labels, batch=50, steps=3, seed=0))
    assert len(batches) == 3 and set(batches[0]) == {"positive", "ego"}
    seen = torch.cat([b["positive"] for b in batches])
    assert set(seen.flatten().tolist()) == set(range(6))  # all of them, nothing else
    for b in batches:
        torch.testing.assert_close(b["ego"], -b["positive"])  # rows stay together


def test_each_batch_draws_one_of_a_states_positives_uniformly() -> None:
    """State s has positives 10 s + 0..3: a batch row holds one of its own state's, and over
    8000 draws each of the four comes up a quarter of the time (binomial sd 0.005; within 0.03)."""
    positives = 10 * torch.arange(5.0)[:, None, None] + torch.arange(4.0)[None, :, None]
    labels = {"positives": positives, "ego": torch.arange(5.0)[:, None]}
    batches = list(LabelledBatches(labels, batch=400, steps=20, seed=0))
    drawn = torch.cat([b["positive"][:, 0] for b in batches])
    state = torch.cat([b["ego"][:, 0] for b in batches])
    torch.testing.assert_close(torch.div(drawn, 10, rounding_mode="floor"), state)
    shares = torch.bincount((drawn % 10).long(), minlength=4) / len(drawn)
    assert (shares - 0.25).abs().max() < 0.03


def distil_and_score(
    labels: dict[str, torch.Tensor], horizon: int, steer_scale: float = 1.0, steps: int = 300
) -> tuple[ProposerModule, dict[str, float]]:
    """A proposer trained for ``steps`` steps of 16 on ``labels``, and its validation scores on
    all of them."""
    module = ProposerModule(
        world_model(), horizon=horizon, lr=3e-3, max_steps=steps, steer_scale=steer_scale
    )
    trainer = L.Trainer(
        max_steps=steps, logger=False, enable_checkpointing=False, enable_progress_bar=False,
        enable_model_summary=False,
    )  # fmt: skip
    trainer.fit(module, torch.utils.data.DataLoader(LabelledBatches(labels, 16, steps, 0), None))
    batch = torch.utils.data.DataLoader([labels], batch_size=None)
    return module, trainer.validate(module, batch, verbose=False)[0]


def test_the_distilled_proposer_proposes_per_state_what_its_labels_say() -> None:
    """Two kinds of state (an empty BEV and a full one) labelled with opposite manoeuvres (brake
    / throttle): after training, the proposals of each kind are that kind's positive."""
    horizon, n = 4, 32
    full = torch.arange(n) % 2 == 1
    brake, throttle = torch.tensor([0.0, 0.0, 0.8]), torch.tensor([0.0, 0.8, 0.0])
    positive = torch.where(full[:, None], throttle, brake)[:, None].repeat(1, horizon, 1)
    negatives = torch.where(full[:, None], brake, throttle)[:, None, None].repeat(1, 3, horizon, 1)
    labels = {
        "bev": full[:, None, None, None].expand(n, *BEV_SHAPE).half(),
        "ego": torch.zeros(n, 7),
        "positives": positive[:, None],
        "negatives": negatives,
    }
    module, scores = distil_and_score(labels, horizon)
    with torch.no_grad():
        plans = module.proposer.propose(labels["bev"][:2].float(), labels["ego"][:2], n=10)
    assert (plans[0] - brake).abs().mean() < 0.1
    assert (plans[1] - throttle).abs().mean() < 0.1

    # Validation scores it against the best constant plan: far below it (one plan per kind).
    assert scores["proposer/val_mse"] < 0.1 * scores["proposer/val_label_variance"]
    assert scores["proposer/val_label_variance"] == pytest.approx(0.16 * 2 / 3, rel=1e-4)
    # The closest of the 10 proposals is no farther than the prior mean's plan, up to noise.
    assert scores["proposer/val_best_mse"] <= scores["proposer/val_mse"] + 1e-3


def test_with_two_positives_a_state_the_proposals_cover_both() -> None:
    """One kind of state, two good manoeuvres (brake / throttle, K+ = 2): the trained proposals
    come near each of them (the closest within 0.02 MSE of either, where a plan halfway between
    is 0.107 from both) and are spread (std over 0.1 of the action box); the latent is used."""
    horizon, n = 4, 32
    brake, throttle = torch.tensor([0.0, 0.0, 0.8]), torch.tensor([0.0, 0.8, 0.0])
    labels = {
        "bev": torch.zeros(n, *BEV_SHAPE).half(),
        "ego": torch.zeros(n, 7),
        "positives": torch.stack([brake, throttle])[None, :, None].repeat(n, 1, horizon, 1),
        "negatives": torch.full((n, 3, horizon, 3), 0.5),
    }
    _, scores = distil_and_score(labels, horizon)
    assert scores["proposer/val_best_mse"] < 0.02
    assert scores["proposer/val_spread"] > 0.1 and scores["proposer/val_kl"] > 0.1


@pytest.mark.parametrize("steer_scale", [1.0, 0.05])
def test_steer_r2_scores_how_much_of_the_labels_steering_the_proposer_follows(
    steer_scale: float,
) -> None:
    """Two kinds of state labelled with the same pedals and opposite steering (+-0.04, a lane
    change's): val_steer_r2 is 1 - the steer MSE of the prior mean's plan over the labels' steer
    variance (0.04^2), and it is no score where the labels' steer is constant. In the paper's
    unit (1) a +-0.04 steer weighs little in Eq. 15's reconstruction and is fitted late: 300 steps
    gave an R^2 of 0.62 on one machine and over 0.9 on another, 900 steps over 0.98 on both."""
    horizon, n = 4, 32
    full = torch.arange(n) % 2 == 1
    left, right = torch.tensor([-0.04, 0.3, 0.0]), torch.tensor([0.04, 0.3, 0.0])
    positive = torch.where(full[:, None], right, left)[:, None].repeat(1, horizon, 1)
    labels = {
        "bev": full[:, None, None, None].expand(n, *BEV_SHAPE).half(),
        "ego": torch.zeros(n, 7),
        "positives": positive[:, None],
        "negatives": torch.full((n, 3, horizon, 3), 0.5),
    }
    module, scores = distil_and_score(labels, horizon, steer_scale, steps=900)
    with torch.no_grad():
        context = module.proposer.condition(labels["bev"].float(), labels["ego"])
        mean_plan = module.proposer.decode(context, module.proposer.conditional_prior(context).mu)
    steer_mse = (mean_plan[..., 0] - positive[..., 0]).pow(2).mean()
    expected = 1 - float(steer_mse) / 0.04**2
    assert scores["proposer/val_steer_r2"] == pytest.approx(expected, abs=1e-4)
    assert expected > 0.9  # either unit: the plans steer each kind of state its own way
    labels["positives"][..., 0] = 0.0
    assert "proposer/val_steer_r2" not in distil_and_score(labels, horizon, steer_scale)[1]
