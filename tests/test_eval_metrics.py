"""Closed-loop metrics (Bench2Drive DS/SR/efficiency/comfortness, NAVSIM PDMS) and intervals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats

from rawmpc_lit.eval.metrics import (
    COMFORT_BOUNDS,
    INFRACTION_PENALTIES,
    TTC_HORIZONS_S,
    checkpoint_segments,
    comfort_score,
    comfortable_frames,
    comfortness,
    drivable_area_score,
    driving_score,
    efficiency,
    ego_progress_score,
    infraction_penalty,
    is_success,
    kinematics,
    mean_ci,
    no_collision_score,
    pdms,
    poisson_rate,
    route_metrics,
    time_to_collision_score,
    wilson,
)

DT = 0.1


def calm(frames: int) -> dict[str, np.ndarray]:
    """A kinematics dict with every quantity at zero (fully comfortable)."""
    return {name: np.zeros(frames) for name in COMFORT_BOUNDS}


def straight(speed: np.ndarray) -> dict[str, np.ndarray]:
    x = np.concatenate([[0.0], np.cumsum(speed[:-1] * DT)])
    zeros = np.zeros_like(speed)
    return kinematics(x, zeros, zeros, speed, DT)


# ------------------------------------------------------------------ Bench2Drive: DS and success


def test_penalty_constants() -> None:
    assert INFRACTION_PENALTIES == {
        "pedestrian": 0.5,
        "collision_vehicle": 0.6,
        "collision_static": 0.65,
        "red_light": 0.7,
        "stop_sign": 0.8,
        "timeout": 0.7,
    }
    assert TTC_HORIZONS_S == (0.0, 0.3, 0.6, 0.9)


def test_vehicle_and_static_collision_penalty_and_ds() -> None:
    penalty = infraction_penalty({"collision_vehicle": 1, "collision_static": 1})
    assert penalty == pytest.approx(0.6 * 0.65)  # 0.39
    assert driving_score(80.0, penalty) == pytest.approx(80.0 * 0.39)
    summary = route_metrics(80.0, {"collision_vehicle": 1, "collision_static": 1})
    assert summary["driving_score"] == pytest.approx(31.2)
    assert summary["success"] is False


def test_repeated_infractions_multiply_each_time() -> None:
    assert infraction_penalty({"collision_vehicle": 2}) == pytest.approx(0.36)
    assert infraction_penalty({"pedestrian": 1, "red_light": 1, "stop_sign": 1, "timeout": 1}) == (
        pytest.approx(0.5 * 0.7 * 0.8 * 0.7)
    )
    assert infraction_penalty({}) == 1.0
    assert infraction_penalty({"red_light": 0}) == 1.0


def test_off_route_penalty() -> None:
    assert infraction_penalty({}, off_route_pct=25.0) == pytest.approx(0.75)
    assert infraction_penalty({"stop_sign": 1}, off_route_pct=50.0) == pytest.approx(0.4)
    assert infraction_penalty({}, off_route_pct=100.0) == 0.0


def test_success_needs_completion_and_no_infraction() -> None:
    assert is_success(100.0, {})
    assert is_success(100.0, {"collision_vehicle": 0})
    assert not is_success(100.0, {"collision_vehicle": 1})
    assert not is_success(99.9, {})
    assert not is_success(100.0, {}, off_route_pct=0.5)


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: infraction_penalty({"speeding": 1}), "speeding"),
        (lambda: infraction_penalty({"red_light": -1}), "red_light.*>= 0"),
        (lambda: infraction_penalty({"red_light": 1.5}), "integer"),
        (lambda: infraction_penalty({}, off_route_pct=101.0), "off_route_pct"),
        (lambda: infraction_penalty({}, off_route_pct=-1.0), "off_route_pct"),
        (lambda: driving_score(100.5, 1.0), "route_completion"),
        (lambda: driving_score(-0.1, 1.0), "route_completion"),
        (lambda: driving_score(50.0, 1.2), "penalty"),
        (lambda: driving_score(math.nan, 1.0), "route_completion"),
        (lambda: is_success(100.0, {"bogus": 0}), "bogus"),
        (lambda: checkpoint_segments(np.zeros(3), 0.0), "spacing_m"),
        (lambda: kinematics(np.zeros(3), np.zeros(3), np.zeros(2), np.zeros(3), DT), "1-D"),
        (lambda: kinematics(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 0.0), "dt"),
        (lambda: comfortness({"lon_accel": np.zeros(3)}), "missing"),
        (lambda: comfortness(calm(3), window=0), "window"),
        (lambda: efficiency(np.ones(3), np.ones(2), np.zeros(3, int)), "equal length"),
        (lambda: pdms(0.3, 1, 1, 1, 1), "nc"),
        (lambda: pdms(1, 0.5, 1, 1, 1), "dac"),
        (lambda: pdms(1, 1, 1.1, 1, 1), "ep"),
        (lambda: pdms(1, 1, 1, 0.2, 1), "ttc"),
        (lambda: pdms(1, 1, 1, 1, 2), "c"),
        (lambda: ego_progress_score(math.nan, 1.0), "progress_m"),
        (lambda: drivable_area_score(np.ones((2, 4, 1), bool)), "shape"),
        (lambda: mean_ci([1.0, 2.0], confidence=1.0), "confidence"),
        (lambda: wilson(3, 2), "successes <= trials"),
    ],
)
def test_invalid_inputs_raise_naming_the_problem(call, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        call()


@settings(max_examples=60, deadline=None)
@given(
    rc=st.floats(0.0, 100.0),
    counts=st.dictionaries(st.sampled_from(sorted(INFRACTION_PENALTIES)), st.integers(0, 6)),
    pct=st.floats(0.0, 100.0),
)
def test_ds_is_between_zero_and_rc(rc: float, counts: dict[str, int], pct: float) -> None:
    ds = driving_score(rc, infraction_penalty(counts, pct))
    assert 0.0 <= ds <= rc <= 100.0


# ------------------------------------------------------------------ Bench2Drive: efficiency


def test_checkpoint_segments() -> None:
    ids = checkpoint_segments(np.array([0.0, 9.9, 10.0, 25.0, 49.99]), 10.0)
    assert ids.tolist() == [0, 0, 1, 2, 4]
    assert np.issubdtype(ids.dtype, np.integer)


def test_efficiency_half_speed_is_fifty() -> None:
    other = np.repeat([10.0, 20.0, 30.0], 5)
    seg = np.repeat([0, 1, 2], 5)
    assert efficiency(other / 2, other, seg) == pytest.approx(50.0)


def test_efficiency_skips_segments_without_traffic() -> None:
    ego = np.array([5.0, 5.0, 1.0, 1.0, 9.0, 9.0, 4.0, 4.0])
    other = np.array([10.0, np.nan, np.nan, np.nan, 0.05, 0.1, 4.0, 4.0])
    seg = np.array([0, 0, 1, 1, 2, 2, 3, 3])
    # segment 1 has no data, segment 2's surrounding mean is <= 0.1 m/s: both skipped
    assert efficiency(ego, other, seg) == pytest.approx((50.0 + 100.0) / 2)
    assert math.isnan(efficiency(ego[2:6], other[2:6], seg[2:6]))
    assert math.isnan(efficiency(np.array([]), np.array([]), np.array([], int)))


# ------------------------------------------------------------------ kinematics and comfort


def test_kinematics_constant_acceleration() -> None:
    t = np.arange(40) * DT
    a = 1.5
    kin = straight(3.0 + a * t)
    np.testing.assert_allclose(kin["lon_accel"], a, atol=1e-9)
    np.testing.assert_allclose(kin["lon_jerk"], 0.0, atol=1e-9)
    np.testing.assert_allclose(kin["jerk"], 0.0, atol=1e-9)
    np.testing.assert_allclose(kin["yaw_rate"], 0.0, atol=1e-12)
    np.testing.assert_allclose(kin["lat_accel"], 0.0, atol=1e-12)


def test_kinematics_circle_with_heading_wraparound() -> None:
    v, radius = 8.0, 40.0
    theta = (v / radius) * np.arange(200) * DT  # 4 rad: heading crosses +pi
    heading = np.angle(np.exp(1j * (theta + np.pi / 2)))  # wrapped to (-pi, pi]
    assert np.ptp(heading) > np.pi  # the wrap really happens
    kin = kinematics(
        radius * np.cos(theta), radius * np.sin(theta), heading, np.full_like(theta, v), DT
    )
    np.testing.assert_allclose(kin["yaw_rate"], v / radius, rtol=1e-9)
    np.testing.assert_allclose(kin["lat_accel"], v**2 / radius, rtol=1e-9)
    np.testing.assert_allclose(kin["lon_accel"], 0.0, atol=1e-12)
    np.testing.assert_allclose(kin["yaw_accel"], 0.0, atol=1e-9)


def test_kinematics_single_frame_is_zero() -> None:
    kin = kinematics(np.zeros(1), np.zeros(1), np.ones(1), np.full(1, 7.0), DT)
    assert set(kin) == set(COMFORT_BOUNDS)
    assert all(value.shape == (1,) and not value.any() for value in kin.values())


def test_constant_speed_straight_is_comfortable() -> None:
    kin = straight(np.full(100, 25.0))
    assert comfortness(kin) == 1.0
    assert comfort_score(kin) == 1.0


def test_hard_braking_is_uncomfortable() -> None:
    speed = np.clip(20.0 - 6.0 * np.arange(40) * DT, 0.0, None)  # 6 m/s² for 3.3 s
    kin = straight(speed)
    assert comfortness(kin) < 1.0
    assert comfortness(kin) == 0.0  # both 20-step windows contain braking frames
    assert comfort_score(kin) == 0.0


def test_values_just_inside_every_bound_are_comfortable() -> None:
    kin = calm(60)
    for name, (low, high) in COMFORT_BOUNDS.items():
        kin[name][10] = np.nextafter(high, -np.inf)
        kin[name][30] = np.nextafter(low, np.inf)
    assert comfortable_frames(kin).all()
    assert comfortness(kin) == 1.0


@pytest.mark.parametrize("name", sorted(COMFORT_BOUNDS))
@pytest.mark.parametrize("side", [0, 1])
def test_each_bound_alone_drops_one_window(name: str, side: int) -> None:
    bound = COMFORT_BOUNDS[name][side]
    for value in (bound, bound + (0.5 if side else -0.5)):  # on the bound (open) and beyond
        kin = calm(60)  # three windows of 20
        kin[name][25] = value
        assert comfortness(kin) == pytest.approx(2 / 3)
        assert comfort_score(kin) == 0.0
        assert comfortable_frames(kin).sum() == 59
        # the same value in any other quantity is harmless unless it breaks that one's bound
        for other, (low, high) in COMFORT_BOUNDS.items():
            if other != name and low < value < high:
                moved = calm(60)
                moved[other][25] = value
                assert comfortness(moved) == 1.0


def test_comfort_bounds_values() -> None:
    assert COMFORT_BOUNDS["lon_accel"] == (-4.05, 2.40)
    expected = {"lat_accel": 4.89, "jerk": 8.37, "lon_jerk": 4.13, "yaw_accel": 1.93}
    expected["yaw_rate"] = 0.95
    for name, high in expected.items():
        assert COMFORT_BOUNDS[name] == (-high, high)


def test_comfortness_windows() -> None:
    kin = calm(45)  # two full windows and a partial one (ignored)
    kin["yaw_rate"][42] = 2.0
    assert comfortness(kin) == 1.0
    kin["yaw_rate"][3] = 2.0
    assert comfortness(kin) == 0.5
    assert comfortness(kin, window=5) == pytest.approx(7 / 9)  # 9 full windows, 2 broken
    short = calm(7)  # shorter than one window: the whole trajectory is one window
    assert comfortness(short) == 1.0
    short["jerk"][6] = -9.0
    assert comfortness(short) == 0.0
    assert math.isnan(comfortness(calm(0)))


@settings(max_examples=40, deadline=None)
@given(
    frames=st.integers(1, 80),
    scale=st.floats(0.0, 10.0),
    seed=st.integers(0, 2**16),
    window=st.integers(1, 30),
)
def test_comfortness_in_unit_interval(frames: int, scale: float, seed: int, window: int) -> None:
    rng = np.random.default_rng(seed)
    kin = {name: scale * rng.standard_normal(frames) for name in COMFORT_BOUNDS}
    value = comfortness(kin, window=window)
    assert 0.0 <= value <= 1.0
    if comfort_score(kin) == 1.0:  # every frame comfortable → every window comfortable
        assert value == 1.0


# ------------------------------------------------------------------ NAVSIM PDMS


def test_no_collision_score() -> None:
    assert no_collision_score(False, False) == 1.0
    assert no_collision_score(False, True) == 0.5
    assert no_collision_score(True, False) == 0.0
    assert no_collision_score(True, True) == 0.0


def test_drivable_area_score() -> None:
    corners = np.ones((10, 4), bool)
    assert drivable_area_score(corners) == 1.0
    corners[7, 2] = False
    assert drivable_area_score(corners) == 0.0
    assert drivable_area_score(np.array([True, True])) == 1.0
    assert drivable_area_score(np.array([True, False])) == 0.0


def test_ego_progress_score() -> None:
    assert ego_progress_score(3.0, 4.0) == 1.0  # both below 5 m
    assert ego_progress_score(5.0, 5.0) == 1.0
    assert ego_progress_score(10.0, 40.0) == pytest.approx(0.25)
    assert ego_progress_score(50.0, 40.0) == 1.0  # beating the reference caps at 1
    assert ego_progress_score(-3.0, 40.0) == 0.0  # negative progress counts as 0
    assert ego_progress_score(-30.0, 2.0) == 1.0
    assert ego_progress_score(4.0, 8.0, min_progress_m=10.0) == 1.0


def test_time_to_collision_score() -> None:
    assert time_to_collision_score(np.zeros((5, len(TTC_HORIZONS_S)), bool)) == 1.0
    hits = np.zeros((5, len(TTC_HORIZONS_S)), bool)
    hits[3, 1] = True
    assert time_to_collision_score(hits) == 0.0
    assert time_to_collision_score(np.array([], bool)) == 1.0


def test_pdms_corner_cases() -> None:
    assert pdms(1, 1, 1, 1, 1) == 1.0
    assert pdms(0, 1, 1, 1, 1) == 0.0
    assert pdms(1, 0, 1, 1, 1) == 0.0
    ep, nc, dac = 0.6, 0.5, 1.0
    assert pdms(nc, dac, ep, 0, 0) == pytest.approx(5 * ep / 12 * nc * dac)
    assert pdms(1, 1, 0.0, 1, 1) == pytest.approx(7 / 12)
    static_only = no_collision_score(vehicle_collision=False, static_collision=True)
    assert pdms(static_only, 1, 1, 1, 1) == 0.5


@settings(max_examples=60, deadline=None)
@given(
    nc=st.sampled_from([0.0, 0.5, 1.0]),
    dac=st.sampled_from([0.0, 1.0]),
    own=st.floats(-50.0, 200.0),
    ref=st.floats(-50.0, 200.0),
    ttc=st.sampled_from([0.0, 1.0]),
    c=st.sampled_from([0.0, 1.0]),
)
def test_pdms_in_unit_interval(
    nc: float, dac: float, own: float, ref: float, ttc: float, c: float
) -> None:
    ep = ego_progress_score(own, ref)
    assert 0.0 <= ep <= 1.0
    assert 0.0 <= pdms(nc, dac, ep, ttc, c) <= 1.0


# ------------------------------------------------------------------ intervals


def test_mean_ci_known_values() -> None:
    mean, low, high = mean_ci(np.array([1.0, 2.0, 3.0, 4.0]))
    half = 3.182446 * np.std([1, 2, 3, 4], ddof=1) / 2  # t(0.975, 3) * s / sqrt(4)
    assert mean == 2.5
    assert (low, high) == (pytest.approx(2.5 - half), pytest.approx(2.5 + half))
    _, low90, high90 = mean_ci([1.0, 2.0, 3.0, 4.0], confidence=0.9)
    assert low < low90 < high90 < high
    assert mean_ci([1.0, np.nan, 2.0, 3.0, 4.0, np.inf]) == (mean, low, high)  # finite only
    assert mean_ci([7.0, 7.0]) == (7.0, 7.0, 7.0)
    single = mean_ci([3.0])
    assert single[0] == 3.0 and math.isnan(single[1]) and math.isnan(single[2])
    assert all(math.isnan(v) for v in mean_ci([]))
    assert all(math.isnan(v) for v in mean_ci([np.nan]))
    assert mean_ci([100.0, 100.0, 90.0], bounds=(0.0, 100.0))[2] == 100.0


def test_wilson_known_values() -> None:
    low, high = wilson(5, 20)  # textbook Wilson 95% interval for 5/20
    assert low == pytest.approx(0.1119, abs=1e-3)
    assert high == pytest.approx(0.4687, abs=1e-3)
    z = stats.norm.ppf(0.95)  # 90% interval from the closed form
    p, n = 0.3, 30
    centre = (p + z**2 / (2 * n)) / (1 + z**2 / n)
    half = z / (1 + z**2 / n) * math.sqrt(p * (1 - p) / n + z**2 / (4 * n**2))
    assert wilson(9, 30, confidence=0.9) == (
        pytest.approx(centre - half),
        pytest.approx(centre + half),
    )
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    assert all(math.isnan(v) for v in wilson(0, 0))


def test_poisson_rate_known_values() -> None:
    # Garwood's exact 95% bounds of a count (tabulated: 5 -> [1.6235, 11.6683], 0 -> [0, 3.6889])
    rate, low, high = poisson_rate(5, 2.0)
    assert rate == 2.5
    assert low == pytest.approx(1.6235 / 2, abs=1e-4)
    assert high == pytest.approx(11.6683 / 2, abs=1e-4)
    assert poisson_rate(0, 10.0) == (0.0, 0.0, pytest.approx(0.36889, abs=1e-5))
    assert all(math.isnan(v) for v in poisson_rate(0, 0.0))
    with pytest.raises(ValueError, match="non-negative integer"):
        poisson_rate(1.5, 2.0)
