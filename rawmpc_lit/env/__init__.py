"""The driving layer: highway-env scenarios with the paper's observation, action and events."""

from rawmpc_lit.env.action import ACTION_HIGH, ACTION_LOW, ACTION_NAMES, validate_action
from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.env.observation import EGO_FEATURES
from rawmpc_lit.env.raster import BEV_CHANNELS, SEG_CLASSES, RasterSpec
from rawmpc_lit.env.registry import SCENARIOS, make_env, make_env_from_cfg, register_scenarios
from rawmpc_lit.env.weather import WEATHER_PRESETS, Weather

register_scenarios()

__all__ = [
    "ACTION_HIGH",
    "ACTION_LOW",
    "ACTION_NAMES",
    "BEV_CHANNELS",
    "EGO_FEATURES",
    "EVENT_TYPES",
    "SCENARIOS",
    "SEG_CLASSES",
    "WEATHER_PRESETS",
    "RasterSpec",
    "Weather",
    "make_env",
    "make_env_from_cfg",
    "register_scenarios",
    "validate_action",
]
