"""The probes find a mark the frames show (high AUROC), and not one they do not (~0.5)."""

from __future__ import annotations

import numpy as np
import torch
from helpers import preset

from rawmpc_lit.eval.probe import encode, encoder_probe, raw_probe
from rawmpc_lit.models import WorldModel


def frames(
    n: int, marked: np.ndarray, rng: np.random.Generator
) -> tuple[torch.Tensor, torch.Tensor]:
    bev = rng.random((n, 5, 64, 64), dtype=np.float32) * 0.2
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
