"""``python -m rawmpc_lit.eval.probe --run DIR``: does the world model's encoder see a collision?

A diagnostic for the event heads. Two classifiers learn "a collision happened on the way into this
frame" from the *observed* frames of the run's replay buffer (collision frames and others drawn in
equal numbers) and are scored on the frames of held-out risky episodes (the event quality's: the
run's ``eval.first_seed`` onwards, segments of its ``planner.horizon``):

- ``encoder``: a fresh event decoder on the frozen (target) encoder's state of each frame;
- ``raw_bev``: a small CNN (the BC agent's ``DrivingEncoder``) trained end to end on the raw BEV
  and ego vector, the same frames and labels: how far the data alone goes.

No rollout is involved. When the world model's own event heads fail: a low ``encoder`` AUROC with
a high ``raw_bev`` one points at the representation of a frame, two low ones at the data (too few
or unlike the held-out collisions), two high ones at the predicted dynamics.

Two more readings of the world model itself, on the same held-out episodes:

- ``segmentation_iou``: per class, the IoU of the segmentation decoded from the encoder's state of
  each observed frame (cells summed over all frames; null for a class in none); a class at 0 is
  one the state does not keep;
- ``rollout``: per step ahead ``k``, the mean squared error of the rolled-out state tokens (the
  executed actions, windows padded as in training) against the target encoder's state of the
  frame reached, next to that of holding the current state (the target encoder's, ``hold``, and
  the online encoder's the rollout starts from, ``hold_online``): a rollout above
  ``hold_online`` predicts less than doing nothing.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Iterable
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from omegaconf import OmegaConf
from torch import nn
from torchmetrics.functional.classification import binary_auroc

from rawmpc_lit.agents.bc import DrivingEncoder
from rawmpc_lit.env import SEG_CLASSES, make_env_from_cfg
from rawmpc_lit.env_configs import env_node
from rawmpc_lit.eval.events import risky_episode
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.windows import Episode, episode_windows
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.models.decoders import EventDecoder
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.paths import missing_files


def _tensor(array: np.ndarray) -> torch.Tensor:
    return torch.from_numpy(np.asarray(array, dtype=np.float32))


@torch.no_grad()
def encode(model: WorldModel, bev: torch.Tensor, ego: torch.Tensor) -> torch.Tensor:
    """The target encoder's state tokens ``(n, S, d)`` of single frames."""
    return torch.cat(
        [model.target_encoder(b[:, None], e[:, None])[:, 0] for b, e in _chunks((bev, ego))]
    )


def fit_classifier(
    logits: Callable[..., torch.Tensor],
    parameters: Iterable[nn.Parameter],
    train: tuple[tuple[torch.Tensor, ...], torch.Tensor],
    test: tuple[tuple[torch.Tensor, ...], torch.Tensor],
    steps: int = 600,
    batch: int = 64,
    seed: int = 0,
) -> dict[str, float]:
    """Train ``logits(*inputs)`` on ``train`` (inputs, boolean labels), half of each batch
    positives; score it on ``test``."""
    generator = torch.Generator().manual_seed(seed)
    optimizer = torch.optim.Adam(parameters, lr=1e-3)
    inputs, labels = train
    positives, negatives = torch.nonzero(labels).flatten(), torch.nonzero(~labels).flatten()
    if not len(positives) or not len(negatives):
        raise ValueError("the training frames need both collision and other frames")
    half = batch // 2
    for _ in range(steps):
        index = torch.cat(
            [
                positives[torch.randint(len(positives), (half,), generator=generator)],
                negatives[torch.randint(len(negatives), (batch - half,), generator=generator)],
            ]
        )
        loss = F.binary_cross_entropy_with_logits(
            logits(*(x[index] for x in inputs)), labels[index].float()
        )
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    test_inputs, test_labels = test
    with torch.no_grad():
        p = torch.sigmoid(torch.cat([logits(*chunk) for chunk in _chunks(test_inputs)]))
    return {
        "auroc": float(binary_auroc(p, test_labels.long())),
        "mean_p_pos": float(p[test_labels].mean()),
        "mean_p_neg": float(p[~test_labels].mean()),
        "train_positives": len(positives),
        "test_positives": int(test_labels.sum()),
        "test_frames": len(test_labels),
    }


def _chunks(inputs: tuple[torch.Tensor, ...], size: int = 256):
    for i in range(0, len(inputs[0]), size):
        yield tuple(x[i : i + size] for x in inputs)


def encoder_probe(
    model: WorldModel,
    train: tuple[torch.Tensor, torch.Tensor],
    test: tuple[torch.Tensor, torch.Tensor],
    steps: int = 600,
    seed: int = 0,
) -> dict[str, float]:
    """A fresh ``EventDecoder``'s collision output on frozen states ``(n, S, d)``."""
    torch.manual_seed(seed)
    head = EventDecoder(model.cfg)
    return fit_classifier(
        lambda states: head(states, None)[:, :2].max(dim=1).values,
        head.parameters(),
        ((train[0],), train[1]),
        ((test[0],), test[1]),
        steps,
        seed=seed,
    )


def raw_probe(
    train: tuple[tuple[torch.Tensor, torch.Tensor], torch.Tensor],
    test: tuple[tuple[torch.Tensor, torch.Tensor], torch.Tensor],
    steps: int = 600,
    seed: int = 0,
) -> dict[str, float]:
    """A ``DrivingEncoder`` and a linear output, trained end to end on ``(bev, ego)`` frames."""
    torch.manual_seed(seed)
    encoder = DrivingEncoder(train[0][0].shape[1])
    output = nn.Linear(encoder.features, 1)
    return fit_classifier(
        lambda bev, ego: output(encoder(bev, ego))[:, 0],
        [*encoder.parameters(), *output.parameters()],
        train,
        test,
        steps,
        seed=seed,
    )


def class_iou(predicted: np.ndarray, truth: np.ndarray) -> dict[str, float | None]:
    """IoU of each of ``SEG_CLASSES`` between label maps of any shape, cells summed over all of
    them (``None`` for a class in neither)."""
    out: dict[str, float | None] = {}
    for c, name in enumerate(SEG_CLASSES):
        p, t = predicted == c, truth == c
        union = int((p | t).sum())
        out[name] = int((p & t).sum()) / union if union else None
    return out


@torch.no_grad()
def segmentation_iou(model: WorldModel, episodes: list[Episode]) -> dict[str, float | None]:
    """``class_iou`` of the segmentation decoded from the encoder's state of every frame."""
    if model.seg_decoder is None:
        return {}
    predicted = []
    for episode in episodes:
        for bev, ego in _chunks((_tensor(episode["bev"]), _tensor(episode["ego"]))):
            state = model.encoder(bev[:, None], ego[:, None])[:, 0]
            predicted.append(model.decode(state).seg_logits.argmax(1).numpy())
    truth = np.concatenate([e["seg"] for e in episodes])
    return class_iou(np.concatenate(predicted), truth)


@torch.no_grad()
def rollout_errors(
    model: WorldModel, episodes: list[Episode], horizon: int
) -> dict[str, list[float]]:
    """Per step ahead ``k = 1..horizon``: the mean squared error against the target encoder's
    state of the frame reached, over the steps of padded windows inside their episode, of the
    rollout's state tokens (``rollout``), of the target encoder's current state (``hold``) and of
    the online encoder's current state the rollout starts from (``hold_online``: a rollout that
    changes nothing); ``steps``: how many."""
    h = model.cfg.history
    sums = {name: np.zeros(horizon) for name in ("rollout", "hold", "hold_online")}
    steps = np.zeros(horizon)
    for episode in episodes:
        w = {k: v.float() for k, v in episode_windows(episode, h, horizon, padded=True).items()}
        cache, state = model.encode_history(
            w["bev"][:, :h], w["ego"][:, :h], w["actions"][:, : h - 1]
        )
        rolled = model.rollout(cache, state, w["actions"][:, None, h - 1 :])[:, 0]
        reached = model.target_encoder(w["bev"][:, h:], w["ego"][:, h:])
        now = model.target_encoder(w["bev"][:, h - 1 : h], w["ego"][:, h - 1 : h])
        inside = w["mask"][:, h:].numpy().astype(bool)
        held = (("rollout", rolled), ("hold", now), ("hold_online", state[:, None]))
        for name, states in held:
            error = (states - reached).pow(2).mean(dim=(-2, -1)).numpy()
            sums[name] += np.where(inside, error, 0.0).sum(axis=0)
        steps += inside.sum(axis=0)
    out = {name: (total / np.maximum(steps, 1)).tolist() for name, total in sums.items()}
    out["steps"] = steps.astype(int).tolist()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.eval.probe", description=__doc__)
    parser.add_argument("--run", type=Path, required=True, help="a finished training run dir")
    parser.add_argument(
        "--env",
        help="scenario of the risky episodes, a conf/env/ name (default: the run's own scenario "
        "and config; another scenario is seen through the run's sensor)",
    )
    parser.add_argument("--episodes", type=int, default=30, help="held-out risky episodes")
    parser.add_argument("--steps", type=int, default=600)
    args = parser.parse_args(argv)
    if gone := missing_files(args.run, ("config.yaml", "world_model.ckpt", "buffer.npz")):
        parser.error(f"{args.run} is not a finished run: it lacks {', '.join(gone)}")
    cfg = OmegaConf.load(args.run / "config.yaml")
    env_cfg = OmegaConf.to_container(cfg.env, resolve=True)
    try:
        env = make_env_from_cfg(
            env_node(args.env, sensor=env_cfg["config"]["observation"]) if args.env else env_cfg
        )
    except ValueError as error:
        parser.error(str(error))
    model = WorldModelModule.load_from_checkpoint(args.run / "world_model.ckpt").model.eval()
    buffer = ReplayBuffer.load(args.run / "buffer.npz")
    n = len(buffer)
    labels = torch.from_numpy(buffer.events[:n, :2].max(axis=1) > 0)
    episodes = [
        risky_episode(env, cfg.eval.first_seed + i, cfg.planner.horizon)
        for i in range(args.episodes)
    ]
    test_labels = torch.from_numpy(
        np.concatenate([e["events"][:, :2].max(axis=1) > 0 for e in episodes])
    )
    train_frames = (_tensor(buffer.bev[:n]), _tensor(buffer.ego[:n]))
    test_frames = tuple(_tensor(np.concatenate([e[k] for e in episodes])) for k in ("bev", "ego"))
    results = {
        "encoder": encoder_probe(
            model,
            (encode(model, *train_frames), labels),
            (encode(model, *test_frames), test_labels),
            args.steps,
        ),
        "raw_bev": raw_probe((train_frames, labels), (test_frames, test_labels), args.steps),
        "segmentation_iou": segmentation_iou(model, episodes),
        "rollout": rollout_errors(model, episodes, cfg.planner.horizon),
    }
    print(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
