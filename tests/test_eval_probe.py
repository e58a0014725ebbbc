"""The probes find a mark the frames show (high AUROC), and not one they do not (~0.5)."""

from __future__ import annotations

import numpy as np
import torch
from helpers import preset

from rawmpc_lit.eval.probe import encode, encoder_probe, raw_probe
from rawmpc_lit.models import WorldModel


def frames(n: int, marked: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    bev = rng.random((n, 5, 64, 64), dtype=np.float32) * 0.2
    bev[marked, 2, 28:36, 28:36] = 1.0  # a vehicle right on the ego
    return bev, np.zeros((n, 7), dtype=np.float32)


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

    def tensors(n: int, marked: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        return tuple(torch.from_numpy(x) for x in frames(n, marked, rng))

    train = (tensors(300, labels), torch.from_numpy(labels))
    found = raw_probe(train, (tensors(200, test_labels), torch.from_numpy(test_labels)), steps=100)
    assert found["auroc"] > 0.95 and found["train_positives"] == labels.sum()
    unmarked = (tensors(200, np.zeros(200, bool)), torch.from_numpy(test_labels))
    assert abs(raw_probe(train, unmarked, steps=100)["auroc"] - 0.5) < 0.15
