"""Closed-loop driving metrics as pure numpy functions (design doc §5).

Two families:

* Bench2Drive-style per-route metrics: route completion, infraction penalty, driving score,
  success, efficiency and comfortness.
* NAVSIM-style PDMS on one short rollout: NC · DAC · (5·EP + 5·TTC + 2·C) / 12.

Plus the two interval helpers the reports use (Student-t mean interval, Wilson proportion
interval). Nothing here touches torch or the environment; geometry (collisions, corners on road,
TTC projections) is computed elsewhere and passed in as booleans.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from scipy import stats

__all__ = [
    "COMFORT_BOUNDS",
    "INFRACTION_PENALTIES",
    "TTC_HORIZONS_S",
    "checkpoint_segments",
    "comfort_score",
    "comfortable_frames",
    "comfortness",
    "drivable_area_score",
    "driving_score",
    "efficiency",
    "ego_progress_score",
    "infraction_penalty",
    "is_success",
    "kinematics",
    "mean_ci",
    "no_collision_score",
    "pdms",
    "route_metrics",
    "time_to_collision_score",
    "wilson",
]

# --------------------------------------------------------------------------------------------
# Bench2Drive-style route metrics
# --------------------------------------------------------------------------------------------

#: Bench2Drive / CARLA leaderboard penalty coefficient per infraction of each kind.
INFRACTION_PENALTIES: dict[str, float] = {
    "pedestrian": 0.5,
    "collision_vehicle": 0.6,
    "collision_static": 0.65,
    "red_light": 0.7,
    "stop_sign": 0.8,
    "timeout": 0.7,
}

#: Bench2Drive comfort thresholds, SI units (m/s², m/s³, rad/s, rad/s²); open intervals.
COMFORT_BOUNDS: dict[str, tuple[float, float]] = {
    "lon_accel": (-4.05, 2.40),
    "lat_accel": (-4.89, 4.89),
    "jerk": (-8.37, 8.37),
    "lon_jerk": (-4.13, 4.13),
    "yaw_accel": (-1.93, 1.93),
    "yaw_rate": (-0.95, 0.95),
}

#: NAVSIM PDMS time-to-collision projection horizons (s).
TTC_HORIZONS_S: tuple[float, ...] = (0.0, 0.3, 0.6, 0.9)


def _finite_float(value: float, name: str) -> float:
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def _check_route_completion(route_completion: float) -> float:
    rc = _finite_float(route_completion, "route_completion")
    if not 0.0 <= rc <= 100.0:
        raise ValueError(f"route_completion must be in [0, 100] (percent), got {rc}")
    return rc


def _check_infractions(infractions: Mapping[str, int], off_route_pct: float) -> float:
    unknown = sorted(set(infractions) - set(INFRACTION_PENALTIES))
    if unknown:
        raise ValueError(
            f"unknown infraction kinds {unknown}; expected a subset of "
            f"{sorted(INFRACTION_PENALTIES)}"
        )
    for kind, count in infractions.items():
        if isinstance(count, bool) or float(count) != int(count):
            raise ValueError(f"infraction count for {kind!r} must be an integer, got {count!r}")
        if int(count) < 0:
            raise ValueError(f"infraction count for {kind!r} must be >= 0, got {count}")
    pct = _finite_float(off_route_pct, "off_route_pct")
    if not 0.0 <= pct <= 100.0:
        raise ValueError(f"off_route_pct must be in [0, 100] (percent), got {pct}")
    return pct


def infraction_penalty(infractions: Mapping[str, int], off_route_pct: float = 0.0) -> float:
    """Bench2Drive infraction penalty: ∏ coefficient^count × (1 − off_route_pct / 100).

    ``infractions`` maps kinds of :data:`INFRACTION_PENALTIES` to counts (missing kinds count
    0); each infraction multiplies once. ``off_route_pct`` is the percentage of the route driven
    off-route.
    """
    pct = _check_infractions(infractions, off_route_pct)
    penalty = 1.0
    for kind, count in infractions.items():
        penalty *= INFRACTION_PENALTIES[kind] ** int(count)
    return penalty * (1.0 - pct / 100.0)


def driving_score(route_completion: float, penalty: float) -> float:
    """Bench2Drive driving score DS = RC × penalty, with RC in percent (so 0 ≤ DS ≤ RC ≤ 100)."""
    rc = _check_route_completion(route_completion)
    p = _finite_float(penalty, "penalty")
    if not 0.0 <= p <= 1.0:
        raise ValueError(f"penalty must be in [0, 1], got {p}")
    return rc * p


def is_success(
    route_completion: float, infractions: Mapping[str, int], off_route_pct: float = 0.0
) -> bool:
    """Bench2Drive success: the route is completed (RC ≥ 100) with no infraction at all.

    No counted infraction of any kind and no off-route driving (``off_route_pct == 0``).
    """
    rc = _check_route_completion(route_completion)
    pct = _check_infractions(infractions, off_route_pct)
    clean = all(int(count) == 0 for count in infractions.values()) and pct == 0.0
    return rc >= 100.0 and clean


def route_metrics(
    route_completion: float, infractions: Mapping[str, int], off_route_pct: float = 0.0
) -> dict[str, float | bool]:
    """Bench2Drive per-route summary: RC, penalty, DS and success in one dict."""
    penalty = infraction_penalty(infractions, off_route_pct)
    return {
        "route_completion": _check_route_completion(route_completion),
        "penalty": penalty,
        "driving_score": driving_score(route_completion, penalty),
        "success": is_success(route_completion, infractions, off_route_pct),
    }


def checkpoint_segments(progress_m: np.ndarray, spacing_m: float) -> np.ndarray:
    """Checkpoint-segment id per frame, ``floor(progress / spacing)`` (Bench2Drive efficiency)."""
    spacing = _finite_float(spacing_m, "spacing_m")
    if spacing <= 0.0:
        raise ValueError(f"spacing_m must be > 0, got {spacing}")
    progress = np.asarray(progress_m, dtype=float)
    if progress.ndim != 1:
        raise ValueError(f"progress_m must be 1-D (T,), got shape {progress.shape}")
    if not np.all(np.isfinite(progress)):
        raise ValueError("progress_m must be finite")
    return np.floor(progress / spacing).astype(np.int64)


def efficiency(
    ego_speed: np.ndarray,
    surrounding_speed: np.ndarray,
    segment_id: np.ndarray,
    min_surrounding_speed: float = 0.1,
) -> float:
    """Bench2Drive efficiency: 100 × mean ego speed / mean surrounding speed, averaged over
    checkpoint segments.

    ``surrounding_speed`` is the per-frame mean speed of the surrounding vehicles, NaN where no
    vehicle is around. Per segment, the ego mean is over all its frames and the surrounding
    mean over its frames with data; a segment with no data or a surrounding mean
    ≤ ``min_surrounding_speed`` (m/s) is skipped. NaN if every segment is skipped.
    """
    ego = np.asarray(ego_speed, dtype=float)
    other = np.asarray(surrounding_speed, dtype=float)
    seg = np.asarray(segment_id)
    if ego.ndim != 1 or other.shape != ego.shape or seg.shape != ego.shape:
        raise ValueError(
            "ego_speed, surrounding_speed and segment_id must be 1-D of equal length, got "
            f"shapes {ego.shape}, {other.shape}, {seg.shape}"
        )
    if not np.all(np.isfinite(ego)):
        raise ValueError("ego_speed must be finite")
    if seg.size and not (np.issubdtype(seg.dtype, np.integer) or np.all(seg == np.round(seg))):
        raise ValueError("segment_id must hold integer ids")
    ratios = []
    for s in np.unique(seg):
        in_seg = seg == s
        known = other[in_seg][np.isfinite(other[in_seg])]
        if known.size == 0:
            continue
        other_mean = float(known.mean())
        if other_mean <= min_surrounding_speed:
            continue
        ratios.append(100.0 * float(ego[in_seg].mean()) / other_mean)
    return float(np.mean(ratios)) if ratios else math.nan


def kinematics(
    x: np.ndarray, y: np.ndarray, heading: np.ndarray, speed: np.ndarray, dt: float
) -> dict[str, np.ndarray]:
    """Per-frame kinematic quantities for the Bench2Drive comfort bounds.

    ``lon_accel`` = d speed/dt, ``yaw_rate`` = d unwrap(heading)/dt, ``lat_accel`` =
    speed × yaw_rate, ``jerk`` = d|(lon_accel, lat_accel)|/dt, ``lon_jerk`` = d lon_accel/dt,
    ``yaw_accel`` = d yaw_rate/dt, all by ``np.gradient`` with spacing ``dt``. ``x`` and ``y``
    are only shape-checked (the quantities derive from speed and heading). Length-1 input gives
    zeros.
    """
    step = _finite_float(dt, "dt")
    if step <= 0.0:
        raise ValueError(f"dt must be > 0, got {step}")
    arrays = {
        name: np.asarray(value, dtype=float)
        for name, value in (("x", x), ("y", y), ("heading", heading), ("speed", speed))
    }
    shape = arrays["speed"].shape
    if len(shape) != 1 or any(a.shape != shape for a in arrays.values()):
        raise ValueError(
            "x, y, heading and speed must be 1-D of equal length, got shapes "
            + ", ".join(f"{k}={a.shape}" for k, a in arrays.items())
        )
    names = ("lon_accel", "lat_accel", "jerk", "lon_jerk", "yaw_rate", "yaw_accel")
    if shape[0] < 2:
        return {name: np.zeros(shape) for name in names}
    speed_arr = arrays["speed"]
    lon_accel = np.gradient(speed_arr, step)
    yaw_rate = np.gradient(np.unwrap(arrays["heading"]), step)
    lat_accel = speed_arr * yaw_rate
    return {
        "lon_accel": lon_accel,
        "lat_accel": lat_accel,
        "jerk": np.gradient(np.hypot(lon_accel, lat_accel), step),
        "lon_jerk": np.gradient(lon_accel, step),
        "yaw_rate": yaw_rate,
        "yaw_accel": np.gradient(yaw_rate, step),
    }


def comfortable_frames(kin: Mapping[str, np.ndarray]) -> np.ndarray:
    """Per-frame bool: every quantity of :data:`COMFORT_BOUNDS` strictly inside its interval
    (Bench2Drive comfort thresholds). NaN counts as uncomfortable."""
    missing = sorted(set(COMFORT_BOUNDS) - set(kin))
    if missing:
        raise ValueError(f"kinematics dict is missing {missing}")
    values = {name: np.asarray(kin[name], dtype=float) for name in COMFORT_BOUNDS}
    shape = values["lon_accel"].shape
    if len(shape) != 1 or any(v.shape != shape for v in values.values()):
        raise ValueError(
            "kinematic quantities must be 1-D of equal length, got shapes "
            + ", ".join(f"{k}={v.shape}" for k, v in values.items())
        )
    ok = np.ones(shape, dtype=bool)
    for name, (low, high) in COMFORT_BOUNDS.items():
        ok &= (values[name] > low) & (values[name] < high)
    return ok


def comfortness(kin: Mapping[str, np.ndarray], window: int = 20) -> float:
    """Bench2Drive comfortness: share of ``window``-frame blocks whose frames are all comfortable.

    Blocks are consecutive and non-overlapping; a trailing partial block is ignored unless the
    trajectory is shorter than one window (then it is one window). Empty trajectory: NaN.
    """
    if isinstance(window, bool) or int(window) != window or window < 1:
        raise ValueError(f"window must be a positive integer, got {window!r}")
    ok = comfortable_frames(kin)
    if ok.size == 0:
        return math.nan
    if ok.size < window:
        return float(ok.all())
    blocks = ok[: (ok.size // window) * window].reshape(-1, window)
    return float(blocks.all(axis=1).mean())


# --------------------------------------------------------------------------------------------
# NAVSIM PDMS
# --------------------------------------------------------------------------------------------


def no_collision_score(vehicle_collision: bool, static_collision: bool) -> float:
    """NAVSIM PDMS no-at-fault-collision NC: 0 with a vehicle collision, ½ with only static-object
    collisions, else 1."""
    if vehicle_collision:
        return 0.0
    return 0.5 if static_collision else 1.0


def drivable_area_score(corners_on_road: np.ndarray) -> float:
    """NAVSIM PDMS drivable-area compliance DAC: 0 if any corner of any frame is off the drivable
    area, else 1. ``corners_on_road`` is bool, shape (T, 4) or (T,)."""
    on_road = np.asarray(corners_on_road)
    if on_road.ndim not in (1, 2):
        raise ValueError(f"corners_on_road must have shape (T, 4) or (T,), got {on_road.shape}")
    if on_road.dtype != bool and not np.all(np.isin(on_road, (0, 1))):
        raise ValueError("corners_on_road must be boolean")
    return float(np.all(on_road))


def ego_progress_score(
    progress_m: float, reference_progress_m: float, min_progress_m: float = 5.0
) -> float:
    """NAVSIM PDMS ego progress EP = own / max(reference, own), and 1 if that max ≤
    ``min_progress_m``; negative own progress counts as 0."""
    own = max(_finite_float(progress_m, "progress_m"), 0.0)
    ref = _finite_float(reference_progress_m, "reference_progress_m")
    floor = _finite_float(min_progress_m, "min_progress_m")
    if floor < 0.0:
        raise ValueError(f"min_progress_m must be >= 0, got {floor}")
    best = max(ref, own)
    if best <= floor:
        return 1.0
    return own / best


def time_to_collision_score(hits_ahead: np.ndarray) -> float:
    """NAVSIM PDMS time-to-collision TTC: 0 if any constant-velocity projection (at
    :data:`TTC_HORIZONS_S`) hit an object ahead, else 1."""
    hits = np.asarray(hits_ahead)
    if hits.size and hits.dtype != bool and not np.all(np.isin(hits, (0, 1))):
        raise ValueError("hits_ahead must be boolean")
    return 0.0 if np.any(hits) else 1.0


def comfort_score(kin: Mapping[str, np.ndarray]) -> float:
    """NAVSIM PDMS comfort C: 1 iff every frame is within all :data:`COMFORT_BOUNDS` (an empty
    trajectory is vacuously comfortable)."""
    return float(np.all(comfortable_frames(kin)))


def _check_member(value: float, name: str, allowed: tuple[float, ...]) -> float:
    out = _finite_float(value, name)
    if out not in allowed:
        raise ValueError(f"{name} must be one of {allowed}, got {value!r}")
    return out


def pdms(nc: float, dac: float, ep: float, ttc: float, c: float) -> float:
    """NAVSIM PDM score: NC · DAC · (5·EP + 5·TTC + 2·C) / 12.

    NC ∈ {0, ½, 1}; DAC, TTC, C ∈ {0, 1}; EP ∈ [0, 1].
    """
    nc_v = _check_member(nc, "nc", (0.0, 0.5, 1.0))
    dac_v = _check_member(dac, "dac", (0.0, 1.0))
    ttc_v = _check_member(ttc, "ttc", (0.0, 1.0))
    c_v = _check_member(c, "c", (0.0, 1.0))
    ep_v = _finite_float(ep, "ep")
    if not 0.0 <= ep_v <= 1.0:
        raise ValueError(f"ep must be in [0, 1], got {ep_v}")
    return nc_v * dac_v * (5.0 * ep_v + 5.0 * ttc_v + 2.0 * c_v) / 12.0


# --------------------------------------------------------------------------------------------
# Statistics for reports
# --------------------------------------------------------------------------------------------


def _check_confidence(confidence: float) -> float:
    conf = _finite_float(confidence, "confidence")
    if not 0.0 < conf < 1.0:
        raise ValueError(f"confidence must be in (0, 1), got {conf}")
    return conf


def mean_ci(
    values: np.ndarray,
    confidence: float = 0.95,
    *,
    bounds: tuple[float, float] = (-math.inf, math.inf),
) -> tuple[float, float, float]:
    """Mean and Student-t ``confidence`` interval over the finite values, clipped to ``bounds``.

    Empty → (nan, nan, nan); one value v → (v, nan, nan); all values equal m → (m, m, m).
    """
    conf = _check_confidence(confidence)
    arr = np.asarray(values, dtype=float).ravel()
    arr = arr[np.isfinite(arr)]
    if arr.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(arr.mean())
    if arr.size == 1:
        return mean, math.nan, math.nan
    sem = float(stats.sem(arr))
    if sem == 0.0:
        return mean, mean, mean
    low, high = stats.t.interval(conf, arr.size - 1, loc=mean, scale=sem)
    return mean, float(max(low, bounds[0])), float(min(high, bounds[1]))


def poisson_rate(
    count: float, exposure: float, confidence: float = 0.95
) -> tuple[float, float, float]:
    """``count / exposure`` and Garwood's exact Poisson ``confidence`` interval for it (the
    count's chi-square bounds over the exposure); (nan, nan, nan) without exposure."""
    conf = _check_confidence(confidence)
    if int(count) != count or count < 0:
        raise ValueError(f"count must be a non-negative integer, got {count!r}")
    if not exposure > 0:
        return math.nan, math.nan, math.nan
    alpha = 1.0 - conf
    low = stats.chi2.ppf(alpha / 2, 2 * count) / 2 if count else 0.0
    high = stats.chi2.ppf(1 - alpha / 2, 2 * count + 2) / 2
    return float(count / exposure), float(low / exposure), float(high / exposure)


def wilson(successes: int, trials: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval for the proportion ``successes / trials``; (nan, nan) if no trials."""
    conf = _check_confidence(confidence)
    if int(successes) != successes or int(trials) != trials:
        raise ValueError(f"successes and trials must be integers, got {successes!r}, {trials!r}")
    if not 0 <= successes <= trials:
        raise ValueError(f"need 0 <= successes <= trials, got {successes}, {trials}")
    if trials == 0:
        return math.nan, math.nan
    interval = stats.binomtest(int(successes), int(trials)).proportion_ci(
        confidence_level=conf, method="wilson"
    )
    return float(interval.low), float(interval.high)
