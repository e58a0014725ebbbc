"""The ``conf/env/<scenario>.yaml`` nodes, looked up by name (evaluation's scenarios, training's
extra scenarios)."""

from __future__ import annotations

from typing import Any

from omegaconf import OmegaConf

from rawmpc_lit.paths import CONFIG_DIR


def env_node(scenario: str, weather: Any = None, sensor: Any = None) -> dict[str, Any]:
    """The resolved ``conf/env/<scenario>.yaml`` node; ``weather`` and ``sensor`` (a
    ``config.observation`` node), where given, replace its own."""
    path = CONFIG_DIR / "env" / f"{scenario}.yaml"
    if not path.exists():
        known = sorted(p.stem for p in (CONFIG_DIR / "env").glob("*.yaml"))
        raise ValueError(f"unknown scenario {scenario!r}; choose from {known}")
    node = OmegaConf.load(path)
    if weather is not None:
        node.weather = weather
    if sensor is not None:
        node.config.observation = sensor
    return OmegaConf.to_container(node, resolve=True)
