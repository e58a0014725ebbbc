"""The probes find a mark the frames show (high AUROC), and not one they do not (~0.5); the
segmentation IoU and rollout errors have known answers."""

from __future__ import annotations

import numpy as np
import torch
from helpers import BEV_SHAPE, preset

from rawmpc_lit.eval.probe import class_iou, encode, encoder_probe, raw_probe, rollout_errors
from rawmpc_lit.models import WorldModel


def frames(
    n: int, marked: np.ndarray, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    bev = rng.random((n, *BEV_SHAPE), dtype=np.float32) * 0.2
    bev[marked, 2, 28:36, 28:36] = 1.0  # a vehicle right on the ego
    return torch.from_numpy(bev), torch.zeros(n, 7)


def test_a_mark_the_encoder_sees_is_found_and_noise_is_not() -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    rng = np.random.default_rng(0)
    labels = rng.random(400) < 0.1
    test_labels = rng.random(200) < 0.2
    train = (encode(model, *frames(400, labels, rng)), torch.from_numpy(labels))
    test = (encode(model, *frames(200, test_labels, rng)), torch.from_numpy(test_labels))
    found = encoder_probe(model, train, test, steps=150)
    assert found["auroc"] > 0.95 and found["mean_p_pos"] > found["mean_p_neg"]
    assert found["test_positives"] == test_labels.sum() and found["test_frames"] == 200
    unmarked = (
        encode(model, *frames(200, np.zeros(200, bool), rng)),
        torch.from_numpy(test_labels),
    )
    assert abs(encoder_probe(model, train, unmarked, steps=150)["auroc"] - 0.5) < 0.15


def test_the_raw_bev_probe_finds_the_mark_and_not_noise() -> None:
    rng = np.random.default_rng(1)
    labels, test_labels = rng.random(300) < 0.1, rng.random(200) < 0.2
    train = (frames(300, labels, rng), torch.from_numpy(labels))
    test = (frames(200, test_labels, rng), torch.from_numpy(test_labels))
    found = raw_probe(train, test, steps=100)
    assert found["auroc"] > 0.95 and found["train_positives"] == labels.sum()
    unmarked = (frames(200, np.zeros(200, bool), rng), torch.from_numpy(test_labels))
    assert abs(raw_probe(train, unmarked, steps=100)["auroc"] - 0.5) < 0.15


def test_class_iou_known_answers() -> None:
    truth = np.zeros((2, 4, 4), int)
    truth[0, :2] = 1  # class 1: 8 of the 32 cells
    assert class_iou(truth, truth)["off_road"] == 1.0 and class_iou(truth, truth)["road"] == 1.0
    blind = class_iou(np.zeros_like(truth), truth)  # everything called class 0
    assert blind["off_road"] == 24 / 32 and blind["road"] == 0.0
    assert blind["vehicle"] is None  # in neither map
    shifted = np.zeros_like(truth)
    shifted[0, 1:3] = 1  # 4 of the 8 cells right, 4 more wrong
    assert class_iou(shifted, truth)["road"] == 4 / 12


def static_episode(steps: int, seed: int) -> dict[str, np.ndarray]:
    """``steps`` actions between ``steps + 1`` copies of one random frame."""
    rng = np.random.default_rng(seed)
    frame = rng.random(BEV_SHAPE, dtype=np.float32)
    return {
        "bev": np.repeat(frame[None], steps + 1, axis=0),
        "seg": np.zeros((steps + 1, 64, 64), np.uint8),
        "ego": np.repeat(rng.standard_normal((1, 7)).astype(np.float32), steps + 1, axis=0),
        "events": np.zeros((steps + 1, 4), np.float32),
        "actions": rng.random((steps, 3), dtype=np.float32),
    }


def test_rollout_errors_count_the_steps_inside_and_holding_a_static_scene_is_exact() -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    errors = rollout_errors(model, [static_episode(6, 0), static_episode(2, 1)], horizon=3)
    # Windows anchored on every step with a next one; step k lies inside for 7 - k and 3 - k.
    assert errors["steps"] == [6 + 2, 5 + 1, 4 + 0]
    # Nothing moves: the current state is the answer (the untrained online and target encoders
    # are one copy).
    assert max(errors["hold"]) < 1e-9 and max(errors["hold_online"]) < 1e-9
    model.next_state.reset_parameters()  # a full-size step: the rollout leaves the state
    assert all(
        far > near
        for far, near in zip(
            rollout_errors(model, [static_episode(6, 0)], horizon=3)["rollout"],
            errors["rollout"],
            strict=True,
        )
    )
