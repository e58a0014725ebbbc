"""The imitation-learning baseline (``agent=bc``, the "IL" row of the paper's Table 1).

Behaviour cloning of the IDM/MOBIL expert on RaWMPC's own inputs: a small conv encoder of the BEV
and an MLP of the ego vector (``DrivingEncoder``, also PPO's features extractor) feed an MLP head
whose three outputs are squashed into the action box (steer in [-1, 1], throttle and brake in
[0, 1]). It is regressed (MSE) onto the expert's actions.

Data: ``cfg.train.budget`` environment frames (RaWMPC's whole sample budget) driven through the
``cfg.env`` scenario with ``expert_in_info=True`` by the parallel collector. DAgger-lite: the
EXECUTED action is the expert's plus a little Gaussian noise on steer and throttle
(``agent.noise_steer``, ``agent.noise_throttle``, then clipped into the box), so the ego drifts
off the expert's path and the data covers the expert's recoveries; the LABEL is always the
expert's clean action at the visited state. Optimisation follows the scale preset:
``train.epochs * train.steps_per_epoch`` Adam steps on batches of ``train.batch_size`` frames
drawn with replacement.

Ego normalisation reuses the world model's ``ego_features`` (translation-free speed, heading,
yaw rate and goal offset, scaled), so both methods see the same measurement features.

Writes ``run_dir/bc.ckpt`` (the LightningModule) and the logger's curves under ``bc``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch import nn
from torch.utils.data import DataLoader, RandomSampler, TensorDataset

from rawmpc_lit.env.action import ACTION_HIGH, ACTION_LOW
from rawmpc_lit.env.collector import ParallelCollector, Policy, Scenario, worker_layout
from rawmpc_lit.env.raster import DEFAULT_SENSOR
from rawmpc_lit.env_configs import extra_scenarios
from rawmpc_lit.models.encoders import EGO_FEATURES, ego_features
from rawmpc_lit.stages import make_logger, stage

CHUNK_STEPS = 256
"""Vector steps per collection call: the collector keeps a whole call's frames (``seg`` too) in
float32, the dataset keeps only ``bev`` (float16), ``ego`` and the labels."""


class DrivingEncoder(nn.Module):
    """``(bev (B, C, 64, 64), ego (B, 7))`` -> ``(B, features)``: strided convs over the BEV,
    an MLP over the normalised ego features, concatenated and mixed."""

    def __init__(
        self, bev_channels: int = len(DEFAULT_SENSOR.channels), features: int = 128
    ) -> None:
        super().__init__()
        self.features = features
        self.bev = nn.Sequential(
            nn.Conv2d(bev_channels, 16, 5, stride=2, padding=2),  # 32 x 32
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),  # 16 x 16
            nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1),  # 8 x 8
            nn.ReLU(),
            nn.Conv2d(64, 64, 3, stride=2, padding=1),  # 4 x 4
            nn.ReLU(),
            nn.AdaptiveAvgPool2d(4),
            nn.Flatten(),
            nn.Linear(64 * 4 * 4, features),
            nn.ReLU(),
        )
        self.ego = nn.Sequential(nn.Linear(EGO_FEATURES, 64), nn.ReLU(), nn.Linear(64, 64))
        self.mix = nn.Sequential(nn.Linear(features + 64, features), nn.ReLU())

    def forward(self, bev: torch.Tensor, ego: torch.Tensor) -> torch.Tensor:
        return self.mix(torch.cat([self.bev(bev), self.ego(ego_features(ego))], dim=-1))


class BCPolicy(nn.Module):
    """``(bev, ego)`` -> ``(B, 3)`` (steer, throttle, brake) inside the action box."""

    def __init__(
        self, bev_channels: int = len(DEFAULT_SENSOR.channels), features: int = 128
    ) -> None:
        super().__init__()
        self.encoder = DrivingEncoder(bev_channels, features)
        self.head = nn.Linear(features, 3)
        self.register_buffer("low", torch.from_numpy(ACTION_LOW), persistent=False)
        self.register_buffer("span", torch.from_numpy(ACTION_HIGH - ACTION_LOW), persistent=False)

    def forward(self, bev: torch.Tensor, ego: torch.Tensor) -> torch.Tensor:
        raw = self.head(self.encoder(bev, ego))
        return self.low + self.span * torch.sigmoid(raw)


class BCModule(L.LightningModule):
    """MSE of the policy's action to the expert's, Adam at ``lr``. Batches are
    ``(bev, ego, expert_action)`` tuples (``bev`` may be float16: it is cast here)."""

    def __init__(
        self,
        bev_channels: int = len(DEFAULT_SENSOR.channels),
        features: int = 128,
        lr: float = 1e-3,
        weight_decay: float = 0.0,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.policy = BCPolicy(bev_channels, features)

    def training_step(self, batch: tuple[torch.Tensor, ...], batch_idx: int) -> torch.Tensor:
        bev, ego, expert = batch
        loss = nn.functional.mse_loss(self.policy(bev.float(), ego), expert)
        self.log("train/loss", loss, batch_size=len(ego), prog_bar=True)
        return loss

    def configure_optimizers(self) -> torch.optim.Optimizer:
        return torch.optim.Adam(
            self.policy.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay
        )


def noisy_expert(
    noise_steer: float, noise_throttle: float, rng: np.random.Generator, labels: list[np.ndarray]
) -> Policy:
    """A collector policy that executes the expert's action plus Gaussian steer / throttle noise
    (clipped into the box) and appends the expert's clean action of each step to ``labels``."""
    scale = np.array([noise_steer, noise_throttle, 0.0], dtype=np.float32)

    def policy(obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        if "expert_action" not in info:
            raise KeyError("noisy_expert needs the scenario config expert_in_info=True")
        expert = np.asarray(info["expert_action"], dtype=np.float32)
        labels.append(expert.copy())
        executed = expert + scale * rng.standard_normal(expert.shape).astype(np.float32)
        return np.clip(executed, ACTION_LOW, ACTION_HIGH)

    return policy


def collect_expert_frames(
    env_id: str,
    config: Mapping[str, Any],
    frames: int,
    num_envs: int = 2,
    num_workers: int | None = None,
    noise_steer: float = 0.0,
    noise_throttle: float = 0.0,
    seed: int = 0,
    extra_scenarios: Sequence[Scenario] = (),
) -> dict[str, np.ndarray]:
    """``bev`` (float16), ``ego`` and ``expert`` (the clean labels) of at least ``frames`` frames
    (rounded up to whole vector steps, as RaWMPC's collection is) driven by ``noisy_expert``, in
    ``env_id``'s scenario and the ``extra_scenarios`` (``ParallelCollector``), on ``num_envs``
    envs stepped by at most ``num_workers`` processes (``worker_layout``)."""
    labels: list[np.ndarray] = []
    policy = noisy_expert(noise_steer, noise_throttle, np.random.default_rng(seed), labels)
    bev, ego = [], []
    workers, envs_per_worker = worker_layout(num_envs, num_workers)
    collector = ParallelCollector(
        env_id,
        config,
        num_workers=workers,
        envs_per_worker=envs_per_worker,
        seed=seed,
        extra_scenarios=extra_scenarios,
        overrides={"expert_in_info": True},
    )
    with collector:
        bev_shape = collector.obs["bev"].shape[1:]
        remaining = math.ceil(frames / collector.num_envs)
        while remaining:
            steps = min(CHUNK_STEPS, remaining)
            rollout = collector.collect(policy, steps)
            bev.append(rollout.obs["bev"].reshape(-1, *bev_shape).astype(np.float16))
            ego.append(rollout.obs["ego"].reshape(-1, rollout.obs["ego"].shape[-1]))
            remaining -= steps
    return {
        "bev": np.concatenate(bev),
        "ego": np.concatenate(ego),
        "expert": np.concatenate(labels),
    }


def frame_loader(data: Mapping[str, np.ndarray], steps: int, batch_size: int) -> DataLoader:
    """``steps`` batches of ``batch_size`` frames drawn with replacement."""
    dataset = TensorDataset(*(torch.from_numpy(data[k]) for k in ("bev", "ego", "expert")))
    sampler = RandomSampler(dataset, replacement=True, num_samples=steps * batch_size)
    return DataLoader(dataset, batch_size=batch_size, sampler=sampler)


@stage("env", "train", "agent", "trainer", "seed")
def train_bc(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Collect ``train.budget`` noisy-expert frames, regress the policy on the clean labels."""
    a, t = cfg.agent, cfg.train
    env = OmegaConf.to_container(cfg.env, resolve=True)
    data = collect_expert_frames(
        env["id"],
        env["config"],
        t.budget,
        t.envs,
        t.workers,
        a.noise_steer,
        a.noise_throttle,
        cfg.seed,
        extra_scenarios(cfg),
    )
    steps = t.epochs * t.steps_per_epoch
    module = BCModule(data["bev"].shape[1], a.features, a.lr, a.weight_decay)
    trainer = L.Trainer(
        **OmegaConf.to_container(cfg.trainer, resolve=True),
        max_epochs=1,
        max_steps=steps,
        default_root_dir=str(run_dir),
        logger=make_logger(cfg, run_dir, "bc"),
        enable_checkpointing=False,
        enable_model_summary=False,
    )
    trainer.fit(module, frame_loader(data, steps, t.batch_size))
    trainer.save_checkpoint(run_dir / "bc.ckpt")
    return {
        "collected": len(data["expert"]),
        "steps": steps,
        "loss": float(trainer.callback_metrics["train/loss"]),
    }


class BCAgent:
    """The cloned policy, one env, no state across steps."""

    env_config: Mapping[str, Any] = {}

    def __init__(self, policy: BCPolicy) -> None:
        self.policy = policy.eval()

    def reset(self, env: Any = None) -> None:
        """Nothing to reset: the policy is reactive."""

    def act(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        with torch.inference_mode():
            bev, ego = torch.from_numpy(obs["bev"])[None], torch.from_numpy(obs["ego"])[None]
            return self.policy(bev, ego)[0].numpy().astype(np.float32)


def build_bc(cfg: DictConfig, run_dir: Path) -> BCAgent:
    """``agent=bc`` from a finished run directory's ``bc.ckpt`` (on the CPU)."""
    module = BCModule.load_from_checkpoint(Path(run_dir) / "bc.ckpt", map_location="cpu")
    return BCAgent(module.policy)
