"""``python -m rawmpc_lit.eval.probe --run DIR``: does the world model's encoder see a collision?

A diagnostic for the event heads: a fresh event decoder is trained on the frozen (target)
encoder's state of *observed* frames of the run's replay buffer, collision frames and others
drawn in equal numbers, and scored on the frames of held-out risky episodes (the event
quality's: the run's ``eval.first_seed`` onwards, segments of its ``planner.horizon``). No
rollout is involved, so a low AUROC here points at the representation of a frame, a high one at
the predicted dynamics, when the world model's own event heads fail.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from omegaconf import OmegaConf
from torchmetrics.functional.classification import binary_auroc

from rawmpc_lit.env import make_env
from rawmpc_lit.eval.events import risky_episode
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.models.decoders import EventDecoder
from rawmpc_lit.models.world_model import WorldModel


@torch.no_grad()
def encode(model: WorldModel, bev: np.ndarray, ego: np.ndarray, batch: int = 256) -> torch.Tensor:
    """The target encoder's state tokens ``(n, S, d)`` of single frames."""
    parts = []
    for i in range(0, len(bev), batch):
        b = torch.from_numpy(np.asarray(bev[i : i + batch], dtype=np.float32))[:, None]
        e = torch.from_numpy(np.asarray(ego[i : i + batch], dtype=np.float32))[:, None]
        parts.append(model.target_encoder(b, e)[:, 0])
    return torch.cat(parts)


def probe(
    model: WorldModel,
    train: tuple[torch.Tensor, torch.Tensor],
    test: tuple[torch.Tensor, torch.Tensor],
    steps: int = 600,
    batch: int = 64,
    seed: int = 0,
) -> dict[str, float]:
    """Train a fresh ``EventDecoder``'s collision output on ``train`` (states, boolean labels),
    half of each batch positives; score it on ``test``."""
    generator = torch.Generator().manual_seed(seed)
    torch.manual_seed(seed)
    head = EventDecoder(model.cfg)
    optimizer = torch.optim.Adam(head.parameters(), lr=1e-3)
    states, labels = train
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
        logits = head(states[index], None)[:, :2].max(dim=1).values
        loss = F.binary_cross_entropy_with_logits(logits, labels[index].float())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    test_states, test_labels = test
    with torch.no_grad():
        p = torch.sigmoid(head(test_states, None)[:, :2].max(dim=1).values)
    return {
        "auroc": float(binary_auroc(p, test_labels.long())),
        "mean_p_pos": float(p[test_labels].mean()),
        "mean_p_neg": float(p[~test_labels].mean()),
        "train_positives": len(positives),
        "test_positives": int(test_labels.sum()),
        "test_frames": len(test_labels),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.eval.probe", description=__doc__)
    parser.add_argument("--run", type=Path, required=True, help="a finished training run dir")
    parser.add_argument("--env", default="rawmpc/highway-v0", help="scenario of the risky episodes")
    parser.add_argument("--episodes", type=int, default=30, help="held-out risky episodes")
    parser.add_argument("--steps", type=int, default=600)
    args = parser.parse_args(argv)
    model = WorldModelModule.load_from_checkpoint(args.run / "world_model.ckpt").model.eval()
    buffer = ReplayBuffer.load(args.run / "buffer.npz")
    n = len(buffer)
    train = (
        encode(model, buffer.bev[:n], buffer.ego[:n]),
        torch.from_numpy(buffer.events[:n, :2].max(axis=1) > 0),
    )
    cfg = OmegaConf.load(args.run / "config.yaml")
    env = make_env(args.env)
    episodes = [
        risky_episode(env, cfg.eval.first_seed + i, cfg.planner.horizon)
        for i in range(args.episodes)
    ]
    test = (
        encode(
            model,
            np.concatenate([e["bev"] for e in episodes]),
            np.concatenate([e["ego"] for e in episodes]),
        ),
        torch.from_numpy(np.concatenate([e["events"][:, :2].max(axis=1) > 0 for e in episodes])),
    )
    print(json.dumps(probe(model, train, test, args.steps), indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
