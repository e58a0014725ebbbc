"""The proposer's training set: pseudo-labels from the world model's cost, labelled once and kept;
and a proposer trained on them that proposes per state what its labels say."""

from __future__ import annotations

import lightning as L
import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE, preset

from rawmpc_lit.env.driving import DEFAULT_EVENT_WEIGHTS
from rawmpc_lit.env.raster import DEFAULT_SENSOR
from rawmpc_lit.lit import proposer_data
from rawmpc_lit.lit.proposer_data import (
    LabelledBatches,
    ProposerDataModule,
    label_states,
    pseudo_labels,
    with_frames,
)
from rawmpc_lit.lit.proposer_module import ProposerModule
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.checked import CheckedPredictor
from rawmpc_lit.planning.cost import risk_aware_cost
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.planning.map_check import StaticMapCheck
from rawmpc_lit.planning.predictors import History, LearnedPredictor
from rawmpc_lit.planning.vehicle_check import VehicleCheck

WEIGHTS = DEFAULT_EVENT_WEIGHTS


def world_model() -> WorldModel:
    torch.manual_seed(0)
    return WorldModel(preset("smoke")).eval()


def buffer(episodes: int = 3, length: int = 12) -> ReplayBuffer:
    """Episodes whose executed action at step ``t`` of episode ``e`` is ``(0, t/20, e/10)``; the
    first one is a warm-up clip."""
    rng = np.random.default_rng(0)
    out = ReplayBuffer(capacity=100)
    for e in range(episodes):
        steps = np.arange(length)
        actions = np.stack([np.zeros(length), steps / 20, np.full(length, e / 10)], axis=1)
        out.add(
            e,
            {
                "bev": rng.random((length, *BEV_SHAPE)).astype(np.float32),
                "seg": np.zeros((length, 64, 64), dtype=np.uint8),
                "ego": rng.normal(size=(length, 7)).astype(np.float32),
                "events": np.zeros((length, 4), dtype=np.float32),
                "actions": actions.astype(np.float32),
            },
            warmup=e == 0,
        )
    return out


CHECKS = {
    "plain": (),
    "map_check": (StaticMapCheck(DEFAULT_SENSOR),),
    "both_checks": (StaticMapCheck(DEFAULT_SENSOR), VehicleCheck(DEFAULT_SENSOR, 0.5)),
}


@pytest.mark.parametrize("checks", CHECKS.values(), ids=CHECKS.keys())
def test_pseudo_labels_are_the_cheapest_and_the_costliest_candidates(checks) -> None:
    """Ranked by the cost the agent plans with, the path checks included where they are on."""
    model, h = world_model(), 5
    torch.manual_seed(1)
    history = History(torch.rand(2, h, *BEV_SHAPE), torch.randn(2, h, 7), torch.rand(2, h - 1, 3))
    candidates = torch.rand(2, 12, 3, 3)
    positives, negatives = pseudo_labels(
        model, WEIGHTS, history, candidates, negatives=4, checks=checks, positives=3
    )
    predictor = LearnedPredictor(model)
    if checks:
        predictor = CheckedPredictor(predictor, checks)
    prediction = predictor.predict_candidates(history, candidates)
    costs = risk_aware_cost(
        predictor.goal(history), prediction.displacement, prediction.events, WEIGHTS
    ).total
    for b in range(2):
        torch.testing.assert_close(positives[b], candidates[b, costs[b].argsort()[:3]])
        worst = set(costs[b].argsort()[-4:].tolist())
        chosen = {int((candidates[b] == n).all(dim=(1, 2)).nonzero()) for n in negatives[b]}
        assert chosen == worst
    assert not positives.is_inference() and not negatives.is_inference()
    single, _ = pseudo_labels(model, WEIGHTS, history, candidates, 4, checks)
    torch.testing.assert_close(single, positives[:, :1])  # the paper's: A+ alone
    with pytest.raises(ValueError, match="positives"):
        pseudo_labels(model, WEIGHTS, history, candidates, 4, checks, positives=9)


def test_kinematic_labels_rank_by_the_ego_motion_the_kinematics_give() -> None:
    """With no event weight the cost is progress alone, and from 20 m/s towards a goal straight
    ahead the kinematics move a candidate the farther the more throttle it holds: ``A+`` is full
    throttle and the negatives the three gentlest, whatever motion the untrained model predicts."""
    model, h = world_model(), 5
    ego = torch.zeros(1, h, 7)
    ego[..., 0], ego[..., 5] = 20.0, 500.0  # speed [m/s], goal 500 m ahead
    history = History(torch.rand(1, h, *BEV_SHAPE), ego, torch.zeros(1, h - 1, 3))
    order = torch.randperm(8, generator=torch.Generator().manual_seed(0))
    throttle = torch.linspace(0.0, 1.0, 8)[order]
    candidates = torch.zeros(1, 8, 3, 3)
    candidates[..., 1] = throttle[None, :, None]
    kinematics = EgoKinematics(3.0, 8.0, np.pi / 4, 1.0, frame_seconds=0.1, frames_per_step=5)
    no_risk = dict.fromkeys(WEIGHTS, 0.0)
    positives, negatives = pseudo_labels(
        model, no_risk, history, candidates, negatives=3, kinematics=kinematics
    )
    assert positives[0, 0, 0, 1] == 1.0
    assert sorted(negatives[0, :, 0, 1].tolist()) == pytest.approx([0.0, 1 / 7, 2 / 7])


def test_labelled_states_shapes_and_expert_positives_are_the_executed_actions() -> None:
    model, data = world_model(), buffer()
    labels = label_states(model, WEIGHTS, data, 20, 3, num_samples=6, negatives=2, progress=False)
    assert set(labels) == {"frame", "positives", "negatives"} and labels["frame"].shape == (20,)
    assert labels["positives"].shape == (20, 1, 3, 3)
    assert labels["negatives"].shape == (20, 2, 3, 3)
    assert labels["positives"][..., 0].abs().max() <= 1 and labels["positives"][..., 1:].min() >= 0
    assert 0 <= labels["frame"].min() and labels["frame"].max() < len(data)

    # The frames are the buffer's observations of those slots, as a sampled window holds them.
    states = with_frames(labels, data)
    assert set(states) == {"bev", "ego", "positives", "negatives"}
    frame = labels["frame"].numpy()
    assert states["bev"].dtype == torch.float16 and states["bev"].shape == (20, *BEV_SHAPE)
    np.testing.assert_array_equal(states["bev"].numpy(), data.bev[frame])
    np.testing.assert_array_equal(states["ego"].numpy(), data.ego[frame])
    window = data.sample(4, 5, np.random.default_rng(1), padded_history=5)
    np.testing.assert_array_equal(window["bev"].half().numpy(), data.bev[window["slot"].numpy()])

    # Expert: the executed actions from each warm-up frame on (episode 0's are (0, t/20, 0)).
    expert = label_states(model, WEIGHTS, data, 10, 3, supervision="expert", progress=False)
    assert set(expert) == {"frame", "positives"}
    frame = expert["frame"].numpy()
    assert data.warmup[frame].all()
    np.testing.assert_array_equal(
        expert["positives"][:, 0].numpy(), data.actions[frame[:, None] + np.arange(3)]
    )

    again = label_states(model, WEIGHTS, data, 20, 3, num_samples=6, negatives=2, progress=False)
    torch.testing.assert_close(again, labels)  # the seed fixes them
    several = label_states(
        model, WEIGHTS, data, 20, 3, num_samples=6, negatives=2, progress=False, positives=3
    )
    assert several["positives"].shape == (20, 3, 3, 3)
    torch.testing.assert_close(several["positives"][:, :1], labels["positives"])  # A+ first


def test_label_errors() -> None:
    with pytest.raises(ValueError, match="supervision"):
        label_states(world_model(), WEIGHTS, buffer(), 4, 3, supervision="teacher")
    with pytest.raises(ValueError, match="states"):
        label_states(world_model(), WEIGHTS, buffer(), 0, 3)
    with pytest.raises(ValueError, match="positives"):
        label_states(world_model(), WEIGHTS, buffer(), 4, 3, num_samples=6, positives=5)
    with pytest.raises(ValueError, match="positives"):
        label_states(world_model(), WEIGHTS, buffer(), 4, 3, positives=0)


def test_labels_are_written_once_and_read_back(tmp_path, monkeypatch) -> None:
    path = tmp_path / "labels.pt"

    def module() -> ProposerDataModule:
        return ProposerDataModule(
            world_model(), WEIGHTS, buffer(), 3, states=8, steps=5, batch_size=4,
            num_samples=6, negatives=2, labels_path=path, val_share=0.25,
        )  # fmt: skip

    first = module()
    first.setup()
    assert path.exists() and not path.with_suffix(".partial").exists()
    assert set(torch.load(path, weights_only=True)) == {"frame", "positives", "negatives"}
    assert set(first.labels) == {"bev", "ego", "positives", "negatives"}

    def no_labelling(*args, **kwargs):
        raise AssertionError("labelled again although labels.pt exists")

    monkeypatch.setattr(proposer_data, "label_states", no_labelling)
    second = module()
    second.setup()
    torch.testing.assert_close(second.labels, first.labels)
    batches = list(second.train_dataloader())
    assert len(batches) == 5 and all(b["positive"].shape == (4, 3, 3) for b in batches)

    # The last quarter of the states is held out: never a training batch, the validation batch.
    (held_out,) = list(second.val_dataloader())
    torch.testing.assert_close(held_out["ego"], first.labels["ego"][6:])
    trained = torch.cat([b["ego"] for b in batches])
    assert not (trained[:, None] == held_out["ego"][None]).all(-1).any()
    with pytest.raises(ValueError, match="val_share"):
        ProposerDataModule(world_model(), WEIGHTS, buffer(), 3, 8, 5, 4, val_share=1.0)
    extremes = (
        ProposerDataModule(world_model(), WEIGHTS, buffer(), 3, 2, 5, 4, val_share=v)
        for v in (0.01, 0.99)
    )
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
    labels: dict[str, torch.Tensor], horizon: int, steer_scale: float = 1.0
) -> tuple[ProposerModule, dict[str, float]]:
    """A proposer trained for 300 steps of 16 on ``labels``, and its validation scores on all
    of them."""
    module = ProposerModule(
        world_model(), horizon=horizon, lr=3e-3, max_steps=300, steer_scale=steer_scale
    )
    trainer = L.Trainer(
        max_steps=300, logger=False, enable_checkpointing=False, enable_progress_bar=False,
        enable_model_summary=False,
    )  # fmt: skip
    trainer.fit(module, torch.utils.data.DataLoader(LabelledBatches(labels, 16, 300, 0), None))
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
    variance (0.04^2), and it is no score where the labels' steer is constant."""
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
    module, scores = distil_and_score(labels, horizon, steer_scale)
    with torch.no_grad():
        context = module.proposer.condition(labels["bev"].float(), labels["ego"])
        mean_plan = module.proposer.decode(context, module.proposer.conditional_prior(context).mu)
    steer_mse = (mean_plan[..., 0] - positive[..., 0]).pow(2).mean()
    expected = 1 - float(steer_mse) / 0.04**2
    assert scores["proposer/val_steer_r2"] == pytest.approx(expected, abs=1e-4)
    assert expected > 0.9  # either unit: the plans steer each kind of state its own way
    labels["positives"][..., 0] = 0.0
    assert "proposer/val_steer_r2" not in distil_and_score(labels, horizon, steer_scale)[1]
