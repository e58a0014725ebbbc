"""The ``conf/env/<scenario>.yaml`` nodes, looked up by name (evaluation's scenarios, training's
extra scenarios), and what a run's ``env`` node says about the sensor."""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf

from rawmpc_lit.env.driving import DrivingScenario
from rawmpc_lit.env.raster import RasterSpec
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


def extra_scenarios(cfg: DictConfig) -> list[tuple[str, dict[str, Any]]]:
    """``(env_id, config)`` of ``train.extra_scenarios`` (``conf/env/`` names), each seen through
    ``env``'s sensor and in its weather: the scenarios differ in roads and traffic, not in what the
    agent observes or the conditions it trains in."""
    sensor = OmegaConf.select(cfg, "env.config.observation")
    nodes = [env_node(name, cfg.env.weather, sensor) for name in cfg.train.extra_scenarios]
    return [(node["id"], node["config"]) for node in nodes]


def step_seconds(cfg: DictConfig) -> float:
    """The time between two policy steps of ``cfg.env`` [s] (its ``policy_frequency``, else the
    scenarios' default)."""
    frequency = OmegaConf.select(cfg, "env.config.policy_frequency")
    if frequency is None:
        frequency = DrivingScenario.default_config()["policy_frequency"]
    return 1.0 / frequency


def sensor(cfg: DictConfig) -> RasterSpec:
    """The BEV raster of ``cfg.env`` (its ``config.observation``)."""
    return RasterSpec.from_config(
        OmegaConf.to_container(cfg.env.config, resolve=True).get("observation", {})
    )
