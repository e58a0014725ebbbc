"""Every Hydra env config composes into a working scenario; weather overrides resolve."""

from __future__ import annotations

from pathlib import Path

import pytest
from helpers import BEV_SHAPE
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from rawmpc_lit.env import SCENARIOS, make_env_from_cfg
from rawmpc_lit.paths import CONFIG_DIR

ENV_CONFIGS = sorted(p.stem for p in (CONFIG_DIR / "env").glob("*.yaml"))


def compose_config(name: str, *overrides: str):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(config_name=name, overrides=list(overrides))


def test_one_config_per_scenario() -> None:
    ids = set()
    for name in ENV_CONFIGS:
        ids.add(OmegaConf.load(CONFIG_DIR / "env" / f"{name}.yaml").id)
    assert ids == set(SCENARIOS)


@pytest.mark.parametrize("name", ENV_CONFIGS)
@pytest.mark.parametrize("weather", ["sunny", "rainy"])
def test_env_config_composes_and_builds(name: str, weather: str) -> None:
    cfg = compose_config("demo", f"env={name}", f"env.weather={weather}")
    env_cfg = OmegaConf.to_container(cfg.env, resolve=True)
    assert env_cfg["config"]["weather"] == weather
    env = make_env_from_cfg(env_cfg)
    obs, _ = env.reset(seed=0)
    assert obs["bev"].shape == BEV_SHAPE  # the suite's sensor: 5 BEV channels + 2 of velocity
    assert env.unwrapped.weather.friction == (1.0 if weather == "sunny" else pytest.approx(0.6))
    env.close()


def test_config_files_live_where_the_code_looks() -> None:
    assert Path(CONFIG_DIR, "demo.yaml").is_file()


def test_highway_scale_planner_is_the_default_with_every_event_weight_tripled() -> None:
    default = compose_config("train").planner
    scaled = compose_config("train", "planner=highway_scale", "planner.horizon=5").planner
    weights = dict(default.event_weights)
    assert weights == {
        "collision_vehicle": 30.0,
        "collision_static": 30.0,
        "off_road": 10.0,
        "rule_violation": 15.0,
    }
    assert dict(scaled.event_weights) == {name: 3 * w for name, w in weights.items()}
    assert scaled.horizon == 5
    same = [k for k in default if k not in ("event_weights", "horizon")]
    assert {k: scaled[k] for k in same} == {k: default[k] for k in same}
