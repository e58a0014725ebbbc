"""Weather: the Sunny -> Rainy domain shift of the paper's Table 3, mapped onto highway-env.

Rainy weather degrades the sensor (Gaussian noise and cell dropout on the BEV raster, a shorter
range beyond which other road users are not drawn) and the road (a friction factor that scales the
acceleration and braking limits of every vehicle, the ego included). Segmentation targets stay
ground truth: they are the simulator's annotation, not the sensor's view.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any


@dataclass(frozen=True)
class Weather:
    raster_noise_std: float = 0.0
    """Standard deviation of additive Gaussian noise on every BEV cell."""
    raster_dropout: float = 0.0
    """Probability that a BEV cell reads zero on every channel."""
    sensing_range: float | None = None
    """Other vehicles and obstacles farther than this [m] are not drawn; ``None``: no limit."""
    friction: float = 1.0
    """Scales acceleration and braking limits of every vehicle (1 = dry road)."""

    def __post_init__(self) -> None:
        if self.raster_noise_std < 0:
            raise ValueError(f"raster_noise_std must be >= 0, got {self.raster_noise_std}")
        if not 0 <= self.raster_dropout < 1:
            raise ValueError(f"raster_dropout must be in [0, 1), got {self.raster_dropout}")
        if self.sensing_range is not None and self.sensing_range <= 0:
            raise ValueError(f"sensing_range must be > 0, got {self.sensing_range}")
        if not 0 < self.friction <= 1.5:
            raise ValueError(f"friction must be in (0, 1.5], got {self.friction}")

    @property
    def degrades_sensor(self) -> bool:
        return self.raster_noise_std > 0 or self.raster_dropout > 0

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


WEATHER_PRESETS: dict[str, Weather] = {
    "sunny": Weather(),
    "rainy": Weather(raster_noise_std=0.1, raster_dropout=0.05, sensing_range=30.0, friction=0.6),
}


def resolve_weather(spec: str | Mapping[str, Any] | Weather) -> Weather:
    """A ``Weather`` from a preset name, a mapping of its fields, or a ``Weather``."""
    if isinstance(spec, Weather):
        return spec
    if isinstance(spec, str):
        if spec not in WEATHER_PRESETS:
            raise ValueError(f"unknown weather {spec!r}; choose one of {sorted(WEATHER_PRESETS)}")
        return WEATHER_PRESETS[spec]
    unknown = set(spec) - {f.name for f in fields(Weather)}
    if unknown:
        raise ValueError(f"unknown weather fields {sorted(unknown)}")
    return Weather(**spec)
