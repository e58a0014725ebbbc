"""Vectorised lane geometry agrees with highway-env's own, point by point."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.lane import CircularLane, LineType, SineLane, StraightLane
from hypothesis import given, settings
from hypothesis import strategies as st

from rawmpc_lit.env import geometry

LANES = [
    StraightLane([0, 0], [100, 20], width=4),
    SineLane([0, 0], [80, 0], amplitude=3.0, pulsation=0.2, phase=0.3),
    CircularLane([5, 5], 20, np.pi / 2, -0.2, clockwise=False),
    CircularLane([-5, 0], 15, 0.0, np.pi, clockwise=True),
]

coords = st.floats(-60, 120, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(x=coords, y=coords, lane=st.sampled_from(range(len(LANES))))
def test_local_coordinates_match_highway_env(x: float, y: float, lane: int) -> None:
    lane_obj = LANES[lane]
    point = np.array([x, y])
    lon, lat = geometry.local_coordinates(lane_obj, point)
    ref_lon, ref_lat = lane_obj.local_coordinates(point)
    assert np.isclose(lon, ref_lon, atol=1e-9)
    assert np.isclose(lat, ref_lat, atol=1e-9)


def test_local_coordinates_vectorised_over_arrays() -> None:
    points = np.random.default_rng(0).uniform(-50, 100, size=(7, 5, 2))
    for lane in LANES:
        lon, lat = geometry.local_coordinates(lane, points)
        assert lon.shape == lat.shape == (7, 5)
        ref = np.array([lane.local_coordinates(p) for p in points.reshape(-1, 2)])
        np.testing.assert_allclose(lon.ravel(), ref[:, 0], atol=1e-9)
        np.testing.assert_allclose(lat.ravel(), ref[:, 1], atol=1e-9)


def test_unsupported_lane_type_is_named() -> None:
    class Weird:  # not one of the supported lane geometries
        pass

    with pytest.raises(TypeError, match="Weird"):
        geometry.local_coordinates(Weird(), np.zeros(2))


def test_marking_honours_line_types() -> None:
    lane = StraightLane(
        [0, 0], [50, 0], width=4, line_types=(LineType.CONTINUOUS, LineType.STRIPED)
    )
    lon = np.arange(0.25, 50, 0.5)
    left = geometry.marking_mask(lane, lon, np.full_like(lon, -2.0), 0.3)
    right = geometry.marking_mask(lane, lon, np.full_like(lon, 2.0), 0.3)
    centre = geometry.marking_mask(lane, lon, np.zeros_like(lon), 0.3)
    assert left.all()  # continuous: painted everywhere along the lane
    assert not centre.any()
    painted = np.mod(lon, geometry.STRIPE_SPACING) < geometry.STRIPE_LENGTH
    np.testing.assert_array_equal(right, painted)  # striped: 3 m out of every 4.33 m
    none = StraightLane([0, 0], [50, 0], line_types=(LineType.NONE, LineType.NONE))
    assert not geometry.marking_mask(none, lon, np.full_like(lon, 2.0), 0.3).any()


def test_lanes_at_reports_wrong_way_and_off_road() -> None:
    lanes = [StraightLane([0, 0], [100, 0]), StraightLane([100, 4], [0, 4])]  # two directions
    with_flow = geometry.lanes_at(lanes, np.array([50.0, 0.0]), 0.0)
    against = geometry.lanes_at(lanes, np.array([50.0, 4.0]), 0.0)
    off = geometry.lanes_at(lanes, np.array([50.0, 9.0]), 0.0)
    assert with_flow.on_road and not with_flow.wrong_way
    assert against.on_road and against.wrong_way
    assert not off.on_road and not off.wrong_way
    assert geometry.lanes_at(lanes, np.array([50.0, 6.3]), 0.0, margin=0.5).on_road
