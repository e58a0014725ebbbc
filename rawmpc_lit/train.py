"""``python -m rawmpc_lit.train agent=<name>``: the agent's training stages, in order.

An agent config (``conf/agent/``) lists its ``stages``: functions ``fn(cfg, stage_dir) -> dict``
declared with ``@stage(<config keys>)``, run one after another. Each stage's artifacts are cached
under ``cache_dir`` by the hash of the config keys it depends on, of its code and of the stages
before it (``stage_dirs``), so runs that differ only elsewhere (evaluation settings, a later
stage) reuse them; see ``run``.
RaWMPC's stages are warm-up -> interactive world-model training
(``rawmpc_lit.stages.world_model``), the proposer's pseudo-labels (``rawmpc_lit.stages.labels``)
and self-evaluation distillation (``rawmpc_lit.stages.proposer``).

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
from omegaconf import DictConfig, OmegaConf

from rawmpc_lit.env_configs import extra_scenarios
from rawmpc_lit.fingerprint import code_fingerprint
from rawmpc_lit.hashing import config_hash
from rawmpc_lit.paths import CONFIG_DIR
from rawmpc_lit.stages import Stage, exclusive

log = logging.getLogger(__name__)


BOOKKEEPING = frozenset({"config.yaml", "done.json", "summary.json", ".lock"})
"""Files of a stage directory that belong to it alone (never linked onward)."""


def stage_name(path: str) -> str:
    return path.rsplit(".", 1)[-1]


UNHASHED_KEYS = ("train.workers",)
"""Settings that say how fast a stage runs, never what it makes."""

MODULE = __spec__.name if __spec__ else __name__
"""This module's import name, also under ``python -m rawmpc_lit.train`` (where ``__name__`` is
``__main__``, which no fingerprint can follow): its code is in every stage's key either way."""


def stage_dirs(cfg: DictConfig) -> list[tuple[str, Stage, Path]]:
    """Each stage of ``cfg.agent.stages`` with its cache directory
    ``cache_dir/<stage>/<hash>``: the hash of its config keys (less ``UNHASHED_KEYS``), of its
    code (the ``code_fingerprint`` of the stage's module and of this one, which seeds and runs it),
    of the torch threads it runs with (``torch.get_num_threads()``, as ``set_threads`` leaves it:
    a sum over another number of threads adds in another order, and a training drifts from there;
    PPO's seed 0 ends at a mean episode return of -41.16 on one thread, -37.25 on two) and of the
    stages before it. A stage that reads ``train`` or ``train.extra_scenarios`` also depends on
    the ``conf/env/`` files that ``train.extra_scenarios`` names (the config holds only their
    names): their contents are part of its key."""
    chain, out = "", []
    for path in cfg.agent.stages:
        fn = hydra.utils.get_method(path)
        keys = getattr(fn, "config_keys", None)
        if keys is None:
            raise TypeError(
                f"{path} is not a training stage (declare it with rawmpc_lit.stages.stage)"
            )
        values = {key: resolved(cfg, key) for key in keys}
        values["torch_threads"] = torch.get_num_threads()
        if {"train", "train.extra_scenarios"} & set(keys) and cfg.train.get("extra_scenarios"):
            values["extra_scenario_nodes"] = extra_scenarios(cfg)
        chain = config_hash(
            {"stage": path, "config": values, "after": chain},
            drop=tuple(f"config.{key}" for key in UNHASHED_KEYS),
            code=code_fingerprint((MODULE, fn.__module__)),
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


def stage_summaries(run_dir: Path) -> dict[str, dict]:
    """Stage name -> the statistics ``summary.json`` keeps of each finished stage of ``run_dir``
    (none where it holds no ``summary.json``)."""
    summary_path = Path(run_dir) / "summary.json"
    return json.loads(summary_path.read_text()).get("stages", {}) if summary_path.exists() else {}


def missing_stages(cfg: DictConfig, run_dir: Path) -> list[str]:
    """The training stages of ``cfg.agent`` that ``run_dir`` holds no finished run of (all of
    them where it holds no ``summary.json``)."""
    done = stage_summaries(run_dir)
    return [stage_name(path) for path in cfg.agent.stages if stage_name(path) not in done]


def check_seed(cfg: DictConfig) -> None:
    """Refuse a ``seed`` that is not an integer (``seed=abc`` on the command line), before any
    work."""
    if isinstance(cfg.seed, bool) or not isinstance(cfg.seed, int):
        raise ValueError(f"seed must be an integer, got {cfg.seed!r}")


def run(cfg: DictConfig) -> Path:
    """Run the agent's stages that are not in the cache yet; link their artifacts into
    ``cfg.run_dir`` (with ``config.yaml`` and ``summary.json``) and return it.

    A stage runs in its own cache directory, which links the artifacts of the stages before it;
    it is done when its ``done.json`` exists. Concurrent runs take turns at a stage (its lock), so
    it runs once. A killed stage resumes there (the world-model stage
    from its last checkpoint). Runs that share a stage's configuration share its artifacts."""
    check_seed(cfg)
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
