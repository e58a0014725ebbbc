"""Event-prediction scoring: which steps are scored, and the pooled confusion counts."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE, preset

from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.eval.events import confusion, predicted_events, scores
from rawmpc_lit.models import WorldModel


def collision_episode(steps: int) -> dict[str, np.ndarray]:
    """``steps`` observations, ending in a vehicle collision (on the way into the last)."""
    rng = np.random.default_rng(0)
    events = np.zeros((steps, len(EVENT_TYPES)), dtype=np.float32)
    events[-1, EVENT_TYPES.index("collision_vehicle")] = 1.0
    return {
        "bev": rng.random((steps, *BEV_SHAPE), dtype=np.float32),
        "seg": np.zeros((steps, 64, 64), dtype=np.uint8),
        "ego": np.zeros((steps, 7), dtype=np.float32),
        "events": events,
        "actions": rng.random((steps - 1, 3), dtype=np.float32),
    }


@pytest.mark.parametrize("horizon", [1, 3, 6])
def test_the_final_collision_is_scored_at_every_step_of_the_horizon(horizon: int) -> None:
    model = WorldModel(preset("smoke"))
    steps = 12
    truth, probability, ahead = predicted_events(model, collision_episode(steps), horizon)
    assert ((probability >= 0) & (probability <= 1)).all()
    # One window anchored on every step with a next one; each scores its future steps inside the
    # episode.
    expected_rows = sum(min(horizon, steps - 1 - anchor) for anchor in range(steps - 1))
    assert truth.shape == probability.shape == (expected_rows, len(EVENT_TYPES))
    # The last frame is a future step of `horizon` windows, one per step k = 1..H.
    assert truth[:, EVENT_TYPES.index("collision_vehicle")].sum() == horizon
    assert truth.sum() == horizon
    assert sorted(ahead[truth[:, 0]]) == list(range(1, horizon + 1))
    # Step k is scored once per anchor with k steps left in the episode.
    for k in range(1, horizon + 1):
        assert (ahead == k).sum() == steps - k


def test_an_episode_that_ends_before_its_first_window_is_still_scored() -> None:
    model = WorldModel(preset("smoke"))
    truth, _, ahead = predicted_events(model, collision_episode(3), horizon=10)
    assert ahead.tolist() == [1, 2, 1]  # anchored on step 0 (steps 1, 2), then on step 1
    assert truth.shape[0] == 2 + 1 and truth[:, 0].sum() == 2


def test_confusion_counts_and_pooled_scores() -> None:
    truth = np.zeros((6, 4), dtype=bool)
    probability = np.full((6, 4), 0.1)
    truth[:3, 0] = True  # three vehicle collisions ...
    probability[[0, 1, 4], 0] = 0.9  # ... two found, one false alarm
    truth[5, 1], probability[5, 1] = True, 0.6  # one static collision, found
    counts = confusion(truth, probability)
    assert (counts["collision_vehicle/tp"], counts["collision_vehicle/fp"]) == (2, 1)
    assert (counts["collision_vehicle/fn"], counts["collision_vehicle/tn"]) == (1, 2)
    assert counts["any_collision/tp"] == 3 and counts["any_collision/fn"] == 1
    out = scores(counts)
    assert out["collision_vehicle/recall"] == pytest.approx(2 / 3)
    assert out["collision_vehicle/precision"] == pytest.approx(2 / 3)
    assert out["collision_vehicle/accuracy"] == pytest.approx(4 / 6)
    assert out["any_collision/recall"] == pytest.approx(3 / 4)
    assert np.isnan(out["off_road/recall"]) and out["off_road/accuracy"] == 1.0
    assert out["collision_vehicle/mean_p_pos"] == pytest.approx((0.9 + 0.9 + 0.1) / 3)
    assert out["collision_vehicle/mean_p_neg"] == pytest.approx((0.9 + 0.1 + 0.1) / 3)
    # any collision: the larger of the two probabilities, 0.9 / 0.9 / 0.1 / 0.6 at its positives
    assert out["any_collision/mean_p_pos"] == pytest.approx(2.5 / 4)
    assert confusion(truth, probability, threshold=0.95)["collision_vehicle/tp"] == 0


def test_pooled_auroc_matches_the_exact_one_and_pools_over_episodes() -> None:
    from torchmetrics.functional.classification import binary_auroc

    rng = np.random.default_rng(0)
    truth = np.zeros((2000, 4), dtype=bool)
    truth[:150, 0] = True
    logits = rng.normal(-3.0, 1.5, size=(2000, 4))
    logits[:150, 0] += 1.2  # event steps rank higher, with overlap
    probability = 1 / (1 + np.exp(-logits))
    exact = float(
        binary_auroc(torch.from_numpy(probability[:, 0]), torch.from_numpy(truth[:, 0]).long())
    )
    whole = scores(confusion(truth, probability))["collision_vehicle/auroc"]
    assert whole == pytest.approx(exact, abs=0.01)
    # Two episodes' counts, summed, give the AUROC of the steps of both.
    first, second = (
        confusion(truth[::2], probability[::2]),
        confusion(truth[1::2], probability[1::2]),
    )
    pooled = {key: first[key] + second[key] for key in first}
    assert scores(pooled)["collision_vehicle/auroc"] == pytest.approx(whole)
    assert np.isnan(scores(first)["collision_static/auroc"])  # no static collision: undefined


def test_auroc_per_step_ahead_pools_like_the_whole() -> None:
    """Steps ahead 1 and 2: at k = 1 every collision step ranks above every other step, at k = 2
    none does; the pooled AUROC mixes both, and two episodes' counts pool per k."""
    truth = np.zeros((8, 4), dtype=bool)
    ahead = np.array([1, 1, 1, 1, 2, 2, 2, 2])
    probability = np.full((8, 4), 0.1)
    truth[[0, 4], 0] = True
    probability[0, 0] = 0.9  # k = 1: the collision step above its three others
    probability[5:8, 0] = 0.9  # k = 2: the collision step below its three others
    counts = confusion(truth, probability, ahead=ahead)
    out = scores(counts)
    assert out["any_collision/auroc_k1"] == 1.0 and out["any_collision/auroc_k2"] == 0.0
    # pooled: the 0.9 collision step beats three and ties three, the 0.1 one ties three
    assert out["any_collision/auroc"] == pytest.approx((3 + 1.5 + 1.5 + 0) / (2 * 6))
    assert "any_collision/auroc_k3" not in out and "collision_vehicle/auroc_k1" not in out
    halves = (
        confusion(truth[::2], probability[::2], ahead=ahead[::2]),
        confusion(truth[1::2], probability[1::2], ahead=ahead[1::2]),
    )
    pooled = {key: halves[0].get(key, 0.0) + halves[1].get(key, 0.0) for key in counts}
    assert scores(pooled)["any_collision/auroc_k1"] == 1.0
    assert "any_collision/auroc_k1" not in scores(confusion(truth, probability))  # no ahead


def test_recall_and_precision_per_step_ahead_known_answers() -> None:
    """k = 1: one collision step fires, one does not, and one other step fires (recall 1/2,
    precision 1/2); k = 2: every step fires (recall 1, precision the base rate 1/4); k = 3: no
    collision step and none fires (both undefined). They agree with ``confusion`` at 0.5 on the
    steps of one k."""
    truth = np.zeros((11, 4), dtype=bool)
    ahead = np.array([1, 1, 1, 1, 2, 2, 2, 2, 3, 3, 3])
    probability = np.full((11, 4), 0.2)
    truth[[0, 1, 4], 0] = True
    probability[[0, 2], 0] = 0.7
    probability[4:8, 0] = 0.9
    out = scores(confusion(truth, probability, ahead=ahead))
    assert out["any_collision/recall_k1"] == 0.5 and out["any_collision/precision_k1"] == 0.5
    assert out["any_collision/recall_k2"] == 1.0 and out["any_collision/precision_k2"] == 0.25
    assert np.isnan(out["any_collision/recall_k3"]) and np.isnan(out["any_collision/precision_k3"])
    at_k1 = scores(confusion(truth[:4], probability[:4]))
    assert out["any_collision/recall_k1"] == at_k1["any_collision/recall"]
    assert out["any_collision/precision_k1"] == at_k1["any_collision/precision"]


def test_binned_auroc_known_answers() -> None:
    from rawmpc_lit.eval.events import binned_auroc

    assert binned_auroc(np.array([0, 0, 3]), np.array([5, 0, 0])) == 1.0  # all above
    assert binned_auroc(np.array([3, 0, 0]), np.array([0, 0, 5])) == 0.0  # all below
    assert binned_auroc(np.array([0, 4, 0]), np.array([0, 2, 0])) == 0.5  # one tied bin
    assert binned_auroc(np.array([1, 1]), np.array([1, 1])) == 0.5
    assert np.isnan(binned_auroc(np.array([0, 0]), np.array([1, 1])))
