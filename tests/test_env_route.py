"""Route progress: arc length along the route, monotone, complete at the goal."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.lane import CircularLane, StraightLane
from highway_env.road.road import RoadNetwork

from rawmpc_lit.env.route import Route, RouteTracker


def network() -> RoadNetwork:
    net = RoadNetwork()
    net.add_lane("a", "b", StraightLane([0, 0], [100, 0]))
    net.add_lane("a", "b", StraightLane([0, 4], [100, 4]))
    # A left quarter turn of radius 20 (inner) and 24 (outer) after the straight.
    net.add_lane("b", "c", CircularLane([100, -20], 20, np.pi / 2, 0.0, clockwise=False))
    net.add_lane("b", "c", CircularLane([100, -20], 24, np.pi / 2, 0.0, clockwise=False))
    return net


def test_progress_follows_the_route_across_roads_and_lanes() -> None:
    route = Route.from_nodes(["a", "b", "c"], goal_lane=0, goal_longitudinal=10.0, start=20.0)
    tracker = RouteTracker(network(), route)
    assert tracker.length == pytest.approx(80.0 + 10.0)
    assert tracker.update(np.array([50.0, 0.0])) == pytest.approx(30.0)
    assert tracker.update(np.array([60.0, 4.0])) == pytest.approx(
        40.0
    )  # the other lane counts alike
    assert tracker.update(np.array([55.0, 0.0])) == pytest.approx(40.0)  # never decreases
    lane = network().graph["b"]["c"][1]  # outer lane: its length is scaled to the reference lane's
    tracker.update(lane.position(lane.length / 2, 0.0))
    assert tracker.progress == pytest.approx(80.0 + 10.0)  # capped at the goal
    assert tracker.complete and tracker.completion == pytest.approx(1.0)
    np.testing.assert_allclose(tracker.goal, network().graph["b"]["c"][0].position(10.0, 0.0))


def test_off_route_positions_do_not_advance() -> None:
    tracker = RouteTracker(network(), Route((("a", "b"),), 0, 90.0, 0.0))
    tracker.update(np.array([30.0, 0.0]))
    assert tracker.update(np.array([80.0, 40.0])) == pytest.approx(30.0)


@pytest.mark.parametrize(
    ("route", "message"),
    [
        (Route((("a", "x"),), 0, 10.0), "not in the road network"),
        (Route((("a", "b"),), 0, 10.0, start_longitudinal=50.0), "behind its start"),
    ],
)
def test_bad_routes_are_rejected(route: Route, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        RouteTracker(network(), route)


def test_route_validation() -> None:
    with pytest.raises(ValueError, match="at least one road"):
        Route((), 0, 1.0)
    with pytest.raises(ValueError, match="one lane hint per road"):
        Route((("a", "b"),), 0, 1.0, lanes=(0, 1))
    assert Route((("a", "b"), ("b", "c")), 0, 1.0, lanes=(1, None)).lane_indices() == [
        ("a", "b", 1),
        ("b", "c", None),
    ]
