"""A ``planner`` config node (``conf/planner/``) as the planning code reads it, whichever run
wrote it.

A trained run's ``config.yaml`` holds the planner node of its day, so a run from before an
option (``map_check``, ``terminal_events``, ``calibrated_events``, ...) lacks it. Each of our
options defaults to the paper's behaviour in ``conf/planner/default.yaml``, so such a run,
completed from that file, plans as it did when it was trained.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig, OmegaConf

from rawmpc_lit.paths import CONFIG_DIR

DEFAULTS_FILE = CONFIG_DIR / "planner" / "default.yaml"


def planner_settings(node: Mapping[str, Any] | DictConfig, **overrides: Any) -> dict[str, Any]:
    """``node`` as a plain dict, with ``overrides`` on top and each option it lacks at its value
    in ``conf/planner/default.yaml``."""
    if isinstance(node, DictConfig):
        node = OmegaConf.to_container(node, resolve=True)
    defaults = OmegaConf.to_container(OmegaConf.load(DEFAULTS_FILE), resolve=True)
    unknown = set(overrides) - set(defaults)
    if unknown:
        raise ValueError(f"unknown planner options {sorted(unknown)}; known: {sorted(defaults)}")
    return {**defaults, **node, **overrides}
