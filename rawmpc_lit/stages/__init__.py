"""Training stages: functions ``fn(cfg, stage_dir) -> stats`` that ``python -m rawmpc_lit.train``
runs in order (``agent.stages``), each declaring the config keys its artifacts depend on.

Each stage lives in a module of its own (RaWMPC's here, the baselines' beside their agents): the
stage's cache key holds the code fingerprint of its module's closure, so a module that imports only
what its stage runs keeps an edit of one stage from retraining the others."""

from __future__ import annotations

import fcntl
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig

Stage = Callable[[DictConfig, Path], dict[str, Any] | None]


def stage(*keys: str) -> Callable[[Stage], Stage]:
    """Declare a training stage and the config keys (dotted) its artifacts depend on: with its
    code and the stages before it, they are its cache key (``train.stage_dirs``)."""

    def mark(fn: Stage) -> Stage:
        fn.config_keys = keys  # type: ignore[attr-defined]
        return fn

    return mark


@contextmanager
def exclusive(stage_dir: Path) -> Iterator[None]:
    """Hold the stage directory's lock: jobs of a sweep that share a stage (same cache key) run
    it once, the others wait, then find it done."""
    stage_dir.mkdir(parents=True, exist_ok=True)
    with open(stage_dir / ".lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def make_logger(cfg: DictConfig, run_dir: Path, name: str):
    """``cfg.logger`` (CSV or W&B) writing a stage's training curves under ``run_dir``, as
    version ``name``."""
    return hydra.utils.instantiate(cfg.logger, save_dir=str(run_dir), version=name)
