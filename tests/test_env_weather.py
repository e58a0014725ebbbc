"""Rainy weather: a noisier, shorter-sighted sensor and a slipperier road; labels stay true."""

from __future__ import annotations

import numpy as np
import pytest

from rawmpc_lit.env import WEATHER_PRESETS, Weather, make_env
from rawmpc_lit.env.raster import BEV_CHANNELS, VEHICLE
from rawmpc_lit.env.weather import resolve_weather


def reset(weather, seed: int = 2, **config):
    env = make_env("rawmpc/highway-v0", {"weather": weather, **config})
    obs, _ = env.reset(seed=seed)
    return env, obs


def within_binomial(share: float, p: float, n: int) -> bool:
    """``share`` of ``n`` draws within 4 standard deviations of a rate ``p``."""
    return abs(share - p) <= 4 * np.sqrt(p * (1 - p) / n)


def test_rain_degrades_the_raster_not_the_labels() -> None:
    """The preset's noise and dropout, measured: dropped cells are zero on every channel, and on
    the signed velocity channels of cells with nothing on them the noise is ``N(0, std)``."""
    rain = WEATHER_PRESETS["rainy"]
    _, sunny = reset("sunny")
    _, rainy = reset("rainy")
    np.testing.assert_array_equal(sunny["seg"], rainy["seg"])  # same scene, same ground truth
    occupancy = rainy["bev"][: len(BEV_CHANNELS)]  # the velocity channels after them are signed
    assert occupancy.min() >= 0.0 and np.abs(rainy["bev"]).max() <= 1.0
    kept = rainy["bev"].any(axis=0)
    assert within_binomial(float((~kept).mean()), rain.raster_dropout, kept.size)
    velocity = slice(len(BEV_CHANNELS), None)
    empty = (sunny["bev"][velocity] == 0).all(axis=0) & kept
    noise = rainy["bev"][velocity][:, empty]
    assert noise.size > 5000
    assert abs(float(noise.mean())) < 4 * rain.raster_noise_std / np.sqrt(noise.size)
    assert float(noise.std()) == pytest.approx(rain.raster_noise_std, rel=0.03)


def test_dropout_zeroes_whole_cells() -> None:
    _, obs = reset({"raster_dropout": 0.3})
    dead = (obs["bev"] == 0).all(axis=0)
    _, clean = reset("sunny")
    alive_before = clean["bev"].any(axis=0)
    assert within_binomial(float(dead[alive_before].mean()), 0.3, int(alive_before.sum()))


def test_short_sensing_range_hides_far_vehicles_from_the_raster_only() -> None:
    _, near_only = reset({"sensing_range": 15.0}, vehicles_count=20)
    drawn = near_only["bev"][2] > 0
    labelled = near_only["seg"] == VEHICLE
    assert labelled.sum() > drawn.sum()  # far vehicles are still in the labels
    assert not (drawn & ~labelled).any()


def test_friction_scales_every_vehicles_limits() -> None:
    env, _ = reset({"friction": 0.5}, vehicles_count=5)
    u = env.unwrapped
    assert u.action_type.to_controls(np.array([0.0, 1.0, 0.0]))["acceleration"] == pytest.approx(
        1.5
    )
    others = [v for v in u.road.vehicles if v is not u.vehicle]
    assert others and all(v.COMFORT_ACC_MAX == pytest.approx(1.5) for v in others)
    assert all(v.COMFORT_ACC_MIN == pytest.approx(-2.5) for v in others)
    speed = u.vehicle.speed
    env.step(np.array([0.0, 0.0, 1.0]))
    assert u.vehicle.speed == pytest.approx(speed - 0.5 * 8.0 * 0.5, abs=1e-6)


def test_presets_and_errors() -> None:
    assert resolve_weather("sunny") == Weather()
    assert resolve_weather(WEATHER_PRESETS["rainy"]).friction < 1.0
    with pytest.raises(ValueError, match="unknown weather 'foggy'"):
        resolve_weather("foggy")
    with pytest.raises(ValueError, match="unknown weather fields"):
        resolve_weather({"fog": 1.0})
    with pytest.raises(ValueError, match="raster_dropout"):
        Weather(raster_dropout=1.0)


def test_a_weather_mix_draws_each_episodes_weather() -> None:
    from rawmpc_lit.env import WEATHER_PRESETS, make_env

    env = make_env("rawmpc/highway-v0", {"weather": ["sunny", "rainy"], "vehicles_count": 2})
    drawn = []
    for seed in range(12):
        env.reset(seed=seed)
        u = env.unwrapped
        drawn.append(u.weather)
        assert u.action_type.friction == u.weather.friction  # the dynamics follow the draw
    assert set(drawn) == {WEATHER_PRESETS["sunny"], WEATHER_PRESETS["rainy"]}
