"""``python -m rawmpc_lit.train agent=<name>``: the agent's training stages, in order.

An agent config (``conf/agent/``) lists its ``stages``: functions ``fn(cfg, stage_dir) -> dict``
declared with ``@stage(<config keys>)``, run one after another. Each stage's artifacts are cached
under ``cache_dir`` by the hash of the config keys it depends on, of its code and of the stages
before it (``stage_dirs``), so runs that differ only elsewhere (evaluation settings, a later
stage) reuse them; see ``run``.
RaWMPC's stages are warm-up -> interactive world-model training (``world_model_stage``: the world
model's ``checkpoints/`` and ``buffer.npz``, from which a killed stage resumes, then
``world_model.ckpt``) and self-evaluation distillation (``proposer_stage``: ``labels.pt``, the
labelled states, then ``proposer.ckpt``).

``run_dir`` receives links to every artifact and to each stage's training curves
(``logs/<stage>``), the resolved ``config.yaml`` and ``summary.json`` (each stage's statistics,
time and cache directory).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path
from typing import Any

import hydra
import lightning as L
import torch
from lightning.pytorch.callbacks import ModelCheckpoint
from omegaconf import DictConfig, OmegaConf

from rawmpc_lit.agents.interaction import RiskAwareInteraction
from rawmpc_lit.env.raster import RasterSpec
from rawmpc_lit.env_configs import env_node
from rawmpc_lit.fingerprint import code_fingerprint
from rawmpc_lit.hashing import config_hash
from rawmpc_lit.lit.interaction_data import InteractionDataModule, OnlineCollection
from rawmpc_lit.lit.proposer_data import ProposerDataModule
from rawmpc_lit.lit.proposer_module import ProposerModule
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.models import WorldModelConfig
from rawmpc_lit.paths import CONFIG_DIR
from rawmpc_lit.planning.interaction import EpsilonSchedule, SoftSelection
from rawmpc_lit.stages import Stage, exclusive, stage

log = logging.getLogger(__name__)


def extra_scenarios(cfg: DictConfig) -> list[tuple[str, dict[str, Any]]]:
    """``(env_id, config)`` of ``train.extra_scenarios`` (``conf/env/`` names), each seen through
    ``env``'s sensor and in its weather: the scenarios differ in roads and traffic, not in what the
    agent observes or the conditions it trains in."""
    sensor = OmegaConf.select(cfg, "env.config.observation")
    nodes = [env_node(name, cfg.env.weather, sensor) for name in cfg.train.extra_scenarios]
    return [(node["id"], node["config"]) for node in nodes]


def data_module(cfg: DictConfig) -> InteractionDataModule:
    env = OmegaConf.to_container(cfg.env, resolve=True)
    t = cfg.train
    return InteractionDataModule(
        env["id"],
        env["config"],
        history=cfg.model.history,
        horizon=cfg.planner.horizon,
        budget=t.budget,
        warmup_ratio=t.warmup_ratio,
        epochs=t.epochs,
        steps_per_epoch=t.steps_per_epoch,
        batch_size=t.batch_size,
        capacity=t.capacity,
        num_envs=t.envs,
        num_workers=t.workers,
        seed=cfg.seed,
        extra_scenarios=extra_scenarios(cfg),
    )


def interaction_policy(cfg: DictConfig, module: WorldModelModule) -> RiskAwareInteraction:
    t = cfg.train
    return RiskAwareInteraction(
        module.model,
        cfg.planner.event_weights,
        horizon=cfg.planner.horizon,
        num_samples=t.num_samples,
        sampling=t.sampling,
        schedule=EpsilonSchedule(*t.eps1, *t.eps2),
        selection=SoftSelection(t.k, t.tau_good, t.tau_bad),
        seed=cfg.seed + module.current_epoch,
    )


def make_logger(cfg: DictConfig, run_dir: Path, name: str):
    return hydra.utils.instantiate(cfg.logger, save_dir=str(run_dir), version=name)


def sensor(cfg: DictConfig) -> RasterSpec:
    """The BEV raster of ``cfg.env`` (its ``config.observation``)."""
    return RasterSpec.from_config(
        OmegaConf.to_container(cfg.env.config, resolve=True).get("observation", {})
    )


def world_model_module(cfg: DictConfig) -> WorldModelModule:
    """A fresh ``WorldModelModule`` of ``cfg.model``, reading ``cfg.env``'s BEV channels, with
    ``cfg.train``'s optimisation and event loss."""
    t = cfg.train
    model = OmegaConf.to_container(cfg.model, resolve=True)
    channels = len(sensor(cfg).channels)
    if model.setdefault("bev_channels", channels) != channels:
        raise ValueError(
            f"model.bev_channels={model['bev_channels']} disagrees with the env's raster, which "
            f"has {channels} channels (env.config.observation)"
        )
    model_cfg = WorldModelConfig(**model)
    return WorldModelModule(
        vars(model_cfg),
        lr=t.lr,
        lr_min=t.lr_min,
        max_steps=t.epochs * t.steps_per_epoch,
        event_balance=t.event_balance,
        max_event_pos_weight=t.max_event_pos_weight,
    )


def train_world_model(
    cfg: DictConfig, run_dir: Path, data: InteractionDataModule
) -> dict[str, Any]:
    buffer_path, last = run_dir / "buffer.npz", run_dir / "checkpoints" / "last.ckpt"
    resume = last.exists() and buffer_path.exists()
    if resume:
        log.info("resuming from %s", last)
        data.load_buffer(buffer_path)
    else:
        data.warm_up()
        data.save_buffer(buffer_path)
    module = world_model_module(cfg)
    collection = OnlineCollection(lambda m: interaction_policy(cfg, m), buffer_path)
    trainer = L.Trainer(
        **OmegaConf.to_container(cfg.trainer, resolve=True),
        max_epochs=cfg.train.epochs,
        limit_train_batches=cfg.train.steps_per_epoch,
        default_root_dir=str(run_dir),
        logger=make_logger(cfg, run_dir, "world_model"),
        callbacks=[collection, ModelCheckpoint(dirpath=run_dir / "checkpoints", save_last=True)],
        num_sanity_val_steps=0,
        enable_model_summary=False,
    )
    trainer.fit(module, datamodule=data, ckpt_path=str(last) if resume else None)
    trainer.save_checkpoint(run_dir / "world_model.ckpt")
    return {"collected": data.collected, "modes": collection.modes}


@stage("env", "model", "train", "trainer", "planner.horizon", "planner.event_weights", "seed")
def world_model_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Warm-up clips, then risk-aware interactive training of the world model (Sec. 3.2)."""
    return train_world_model(cfg, run_dir, data_module(cfg))


@stage("proposer", "trainer", "planner.horizon", "planner.event_weights", "seed")
def proposer_stage(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Self-evaluation distillation of the cVAE proposer from the frozen world model (Sec. 3.3):
    ``proposer.states`` buffer states labelled once, then ``proposer.steps`` optimisation steps
    over them."""
    p = cfg.proposer
    world_model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model
    data = ProposerDataModule(
        world_model,
        cfg.planner.event_weights,
        ReplayBuffer.load(run_dir / "buffer.npz"),
        horizon=cfg.planner.horizon,
        states=p.states,
        steps=p.steps,
        batch_size=p.batch_size,
        supervision=p.supervision,
        num_samples=p.num_samples,
        negatives=p.negatives,
        seed=cfg.seed,
        labels_path=run_dir / "labels.pt",
        val_share=p.val_share,
    )
    module = ProposerModule(
        world_model,
        horizon=cfg.planner.horizon,
        latent=p.latent,
        beta_max=p.beta_max,
        contrastive_weight=p.contrastive_weight,
        tau=p.tau,
        lr=p.lr,
        max_steps=p.steps,
    )
    trainer = L.Trainer(
        accelerator=cfg.trainer.accelerator,
        devices=cfg.trainer.devices,
        max_steps=p.steps,
        default_root_dir=str(run_dir),
        logger=make_logger(cfg, run_dir, "proposer"),
        enable_checkpointing=False,
        enable_model_summary=False,
        num_sanity_val_steps=0,
    )
    trainer.fit(module, datamodule=data)
    trainer.save_checkpoint(run_dir / "proposer.ckpt")
    validation = {
        name.split("/", 1)[1]: float(value)
        for name, value in trainer.callback_metrics.items()
        if name.startswith("proposer/val_")
    }
    return {"states": p.states, "steps": p.steps, **validation}


BOOKKEEPING = frozenset({"config.yaml", "done.json", "summary.json", ".lock"})
"""Files of a stage directory that belong to it alone (never linked onward)."""


def stage_name(path: str) -> str:
    return path.rsplit(".", 1)[-1]


UNHASHED_KEYS = ("train.workers",)
"""Settings that say how fast a stage runs, never what it makes."""


def stage_dirs(cfg: DictConfig) -> list[tuple[str, Stage, Path]]:
    """Each stage of ``cfg.agent.stages`` with its cache directory
    ``cache_dir/<stage>/<hash>``: the hash of its config keys (less ``UNHASHED_KEYS``), of its
    code (the ``code_fingerprint`` of the stage's module) and of the stages before it."""
    chain, out = "", []
    for path in cfg.agent.stages:
        fn = hydra.utils.get_method(path)
        keys = getattr(fn, "config_keys", None)
        if keys is None:
            raise TypeError(
                f"{path} is not a training stage (declare it with rawmpc_lit.stages.stage)"
            )
        values = {key: resolved(cfg, key) for key in keys}
        chain = config_hash(
            {"stage": path, "config": values, "after": chain},
            drop=tuple(f"config.{key}" for key in UNHASHED_KEYS),
            code=code_fingerprint((fn.__module__,)),
        )
        out.append((stage_name(path), fn, Path(cfg.cache_dir) / stage_name(path) / chain))
    return out


def resolved(cfg: DictConfig, key: str) -> Any:
    """The plain, resolved value at a dotted ``key``."""
    value = OmegaConf.select(cfg, key, throw_on_missing=True)
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def link_files(source: Path, target: Path) -> None:
    """Symlink ``source``'s artifacts (top-level files) into ``target``, replacing old links."""
    for item in source.iterdir():
        if item.name in BOOKKEEPING or not item.is_file():
            continue
        link = target / item.name
        if link.is_symlink():
            link.unlink()
        if not link.exists():
            link.symlink_to(item.resolve())


def is_trained(cfg: DictConfig, run_dir: Path) -> bool:
    """Whether ``run_dir`` holds a finished run of every training stage of ``cfg.agent``."""
    summary_path = Path(run_dir) / "summary.json"
    if not summary_path.exists():
        return not cfg.agent.stages
    done = json.loads(summary_path.read_text()).get("stages", {})
    return all(stage_name(path) in done for path in cfg.agent.stages)


def run(cfg: DictConfig) -> Path:
    """Run the agent's stages that are not in the cache yet; link their artifacts into
    ``cfg.run_dir`` (with ``config.yaml`` and ``summary.json``) and return it.

    A stage runs in its own cache directory, which links the artifacts of the stages before it;
    it is done when its ``done.json`` exists. Concurrent runs take turns at a stage (its lock), so
    it runs once. A killed stage resumes there (the world-model stage
    from its last checkpoint). Runs that share a stage's configuration share its artifacts."""
    summary: dict[str, Any] = {"stages": {}, "dirs": {}}
    previous: Path | None = None
    for name, fn, stage_dir in stage_dirs(cfg):
        done = stage_dir / "done.json"
        with exclusive(stage_dir):
            if not done.exists():
                if previous is not None:
                    link_files(previous, stage_dir)
                (stage_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
                L.seed_everything(cfg.seed, workers=True)
                log.info("stage %s in %s", name, stage_dir)
                start = time.perf_counter()
                stats = fn(cfg, stage_dir) or {}
                partial = done.with_suffix(".partial")
                partial.write_text(json.dumps({**stats, "seconds": time.perf_counter() - start}))
                partial.replace(done)
            else:
                log.info("stage %s: cached in %s", name, stage_dir)
        summary["stages"][name] = json.loads(done.read_text())
        summary["dirs"][name] = str(stage_dir)
        previous = stage_dir
    run_dir = Path(cfg.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    if previous is not None:
        link_files(previous, run_dir)
    for name, stage_dir in summary["dirs"].items():  # each stage's training curves
        logs, link = Path(stage_dir) / "logs", run_dir / "logs" / name
        if logs.is_dir():
            link.parent.mkdir(exist_ok=True)
            if link.is_symlink():
                link.unlink()
            link.symlink_to(logs.resolve(), target_is_directory=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(cfg, resolve=True))
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2))
    log.info("run complete: %s", run_dir)
    return run_dir


def set_threads(cfg: DictConfig) -> None:
    """Limit torch to ``cfg.threads`` threads (``null``: torch's default, one per core). Runs side
    by side need it: each one's thread pool spinning on every core slows all of them many-fold."""
    if cfg.threads is not None:
        if cfg.threads < 1:
            raise ValueError(f"threads must be >= 1 or null, got {cfg.threads}")
        torch.set_num_threads(cfg.threads)


@hydra.main(config_path=str(CONFIG_DIR), config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> None:
    set_threads(cfg)
    run(cfg)


if __name__ == "__main__":
    main()
