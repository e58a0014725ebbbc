"""Training stages: functions ``fn(cfg, stage_dir) -> stats`` that ``python -m rawmpc_lit.train``
runs in order (``agent.stages``), each declaring the config keys its artifacts depend on."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

Stage = Callable[[DictConfig, Path], dict[str, Any] | None]


def stage(*keys: str) -> Callable[[Stage], Stage]:
    """Declare a training stage and the config keys (dotted) its artifacts depend on: with the
    stages' before it, they are its cache key."""

    def mark(fn: Stage) -> Stage:
        fn.config_keys = keys  # type: ignore[attr-defined]
        return fn

    return mark
