"""Raster geometry: footprints, markings and curved lanes land on exactly the expected cells."""

from __future__ import annotations

import numpy as np
import pytest
from highway_env.road.lane import CircularLane, LineType, SineLane, StraightLane
from highway_env.road.road import RoadNetwork

from rawmpc_lit.env import geometry, make_env
from rawmpc_lit.env.raster import (
    DEFAULT_SENSOR,
    EGO,
    MARKING,
    OBSTACLE,
    ROAD,
    VEHICLE,
    BEVRasterizer,
    Boxes,
    RasterSpec,
    TileMap,
    tiles_for,
)

SPEC = RasterSpec()
CENTRES = SPEC.cell_centres()  # (rows, cols, 2) as (x_fwd, y_right)


def boxes(*items: tuple[float, float, float, float, float]) -> Boxes:
    """Boxes from (x, y, heading, length, width) tuples in the world frame."""
    arr = np.array(items, dtype=float).reshape(-1, 5)
    return Boxes(arr[:, :2], arr[:, 2], arr[:, 3], arr[:, 4], np.zeros((len(arr), 2)))


def straight_road(lanes: int = 3) -> RoadNetwork:
    return RoadNetwork.straight_road_network(lanes, length=500.0)


def render(network: RoadNetwork, ego_xy, ego_heading=0.0, vehicles=None, obstacles=None, spec=SPEC):
    rasterizer = BEVRasterizer(spec)
    return rasterizer.render(
        tiles_for(network, spec),
        np.asarray(ego_xy, dtype=float),
        ego_heading,
        (5.0, 2.0),
        np.zeros(2),
        vehicles if vehicles is not None else Boxes.empty(),
        obstacles if obstacles is not None else Boxes.empty(),
    )


def expected_cells(x: float, y: float, rel_heading: float, length: float, width: float):
    """Cells whose centre lies in the rectangle, by brute force over every cell."""
    out = np.zeros(CENTRES.shape[:2], dtype=bool)
    c, s = np.cos(rel_heading), np.sin(rel_heading)
    for r in range(CENTRES.shape[0]):
        for k in range(CENTRES.shape[1]):
            dx, dy = CENTRES[r, k] - (x, y)
            out[r, k] = abs(dx * c + dy * s) <= length / 2 and abs(-dx * s + dy * c) <= width / 2
    return out


def test_cell_centres_layout() -> None:
    assert CENTRES.shape == (64, 64, 2)
    assert CENTRES[0, 0, 0] == pytest.approx(39.5)  # row 0 is the farthest ahead
    assert CENTRES[-1, 0, 0] == pytest.approx(-23.5)
    assert CENTRES[0, 0, 1] == pytest.approx(-31.5)  # column 0 is on the left
    assert CENTRES[0, -1, 1] == pytest.approx(31.5)


@pytest.mark.parametrize(
    ("dx", "dy", "heading"),
    [(10.3, 0.2, 0.0), (-8.0, 4.4, np.pi / 2), (20.0, -6.1, 0.6), (3.3, 9.9, -2.2)],
)
def test_vehicle_covers_exactly_the_expected_cells(dx: float, dy: float, heading: float) -> None:
    ego_xy, ego_heading = np.array([100.0, 4.0]), 0.3
    fwd = np.array([np.cos(ego_heading), np.sin(ego_heading)])
    right = np.array([-fwd[1], fwd[0]])
    world = ego_xy + dx * fwd + dy * right
    frame = render(
        straight_road(), ego_xy, ego_heading, boxes((*world, ego_heading + heading, 5, 2))
    )
    expected = expected_cells(dx, dy, heading, 5.0, 2.0)
    np.testing.assert_array_equal(frame.bev[2] > 0, expected)
    np.testing.assert_array_equal(frame.seg == VEHICLE, expected & ~expected_cells(0, 0, 0, 5, 2))
    assert expected.sum() >= 8


def test_ego_and_obstacle_layers_and_class_priority() -> None:
    frame = render(straight_road(), (100.0, 4.0), 0.0, obstacles=boxes((112.0, 4.0, 0.0, 2.0, 2.0)))
    ego = expected_cells(0, 0, 0, 5, 2)
    obstacle = expected_cells(12, 0, 0, 2, 2)
    np.testing.assert_array_equal(frame.bev[3] > 0, ego)
    np.testing.assert_array_equal(frame.bev[4] > 0, obstacle)
    assert (frame.seg[ego] == EGO).all()
    assert (frame.seg[obstacle] == OBSTACLE).all()


def test_objects_out_of_view_are_not_drawn() -> None:
    far = boxes((100.0 + 60.0, 4.0, 0.0, 5.0, 2.0), (100.0 - 40.0, 4.0, 0.0, 5.0, 2.0))
    frame = render(straight_road(), (100.0, 4.0), 0.0, far)
    assert not frame.bev[2].any()


def test_markings_where_the_lanes_are() -> None:
    # Three 4 m lanes at y = 0, 4, 8 (centres); boundaries at y = -2, 2, 6, 10. Ego on lane 1.
    frame = render(straight_road(3), (100.0, 4.0), 0.0)
    y_right = CENTRES[0, :, 1]
    column = {y: int(np.argmin(np.abs(y_right - y))) for y in (-6.0, -2.0, 2.0, 6.0, 10.0)}
    marking = frame.bev[1] > 0
    # Outer edges are continuous lines: painted in every row.
    assert marking[:, column[-6.0] - 1 : column[-6.0] + 1].any(axis=1).all()
    assert marking[:, column[6.0] - 1 : column[6.0] + 1].any(axis=1).all()
    # Inner boundaries are striped: painted in some rows, not all.
    inner = marking[:, column[-2.0] - 1 : column[-2.0] + 1].any(axis=1)
    assert 0.5 < inner.mean() < 0.9
    # Lane centres carry no paint; beyond the road edges there is no road.
    for centre in (-4.0, 0.0, 4.0):
        assert not marking[:, int(np.argmin(np.abs(y_right - centre)))].any()
    road = frame.bev[0] > 0
    assert road[:, int(np.argmin(np.abs(y_right - 0.0)))].all()
    assert not road[:, int(np.argmin(np.abs(y_right - 12.0)))].any()
    assert (frame.seg[marking & ~(frame.bev[3] > 0)] == MARKING).all()


def _world_points(ego_xy, heading, spec=SPEC) -> np.ndarray:
    fwd = np.array([np.cos(heading), np.sin(heading)])
    right = np.array([-fwd[1], fwd[0]])
    return np.asarray(ego_xy) + CENTRES[..., :1] * fwd + CENTRES[..., 1:] * right


@pytest.mark.parametrize(
    "lane",
    [
        CircularLane([0, 0], 20, 0.0, 1.5 * np.pi, clockwise=True, line_types=(LineType.NONE,) * 2),
        CircularLane([0, 0], 20, 0.0, -1.5 * np.pi, clockwise=False, width=5),
        SineLane([-60, 0], [60, 0], amplitude=4.0, pulsation=0.1, phase=0.0),
    ],
)
def test_curved_lane_surface_matches_exact_geometry(lane) -> None:
    network = RoadNetwork()
    network.add_lane("a", "b", lane)
    ego_xy, heading = lane.position(lane.length / 3, 0.0), lane.heading_at(lane.length / 3)
    frame = render(network, ego_xy, heading)
    points = _world_points(ego_xy, heading)
    lon, lat = geometry.local_coordinates(lane, points)
    exact = geometry.on_lane(lane, lon, lat)
    # Away from the edges (farther than one tile diagonal) the sampled raster is exact.
    edge = SPEC.tile_resolution * np.sqrt(2)
    clear = (np.abs(np.abs(lat) - lane.width / 2) > edge) & (
        np.minimum(np.abs(lon), np.abs(lon - lane.length)) > edge
    )
    road = frame.bev[0] > 0
    np.testing.assert_array_equal(road[clear], exact[clear])
    assert exact[clear].sum() > 100 and (~exact[clear]).sum() > 100
    assert (frame.seg[road & ~(frame.bev[1] > 0) & ~(frame.bev[3] > 0)] == ROAD).all()


def test_tiles_are_cached_per_geometry() -> None:
    assert tiles_for(straight_road(3), SPEC) is tiles_for(straight_road(3), SPEC)
    assert tiles_for(straight_road(3), SPEC) is not tiles_for(straight_road(2), SPEC)


def test_tile_sampling_outside_the_map_is_off_road() -> None:
    lane = StraightLane([0, 0], [10, 0])
    tiles = TileMap.build([lane], 0.25, 0.6)
    surface, _ = tiles.sample(np.array([[5.0, 0.0], [500.0, 0.0], [-500.0, -500.0]]))
    assert surface.tolist() == [True, False, False]


def test_velocity_channels() -> None:
    spec = RasterSpec(velocity_channels=True)
    moving = Boxes(
        np.array([[110.0, 4.0]]),
        np.zeros(1),
        np.array([5.0]),
        np.array([2.0]),
        np.array([[10.0, 0.0]]),
    )
    frame = render(straight_road(), (100.0, 4.0), 0.0, moving, spec=spec)
    assert frame.bev.shape == (7, 64, 64)
    covered = frame.bev[2] > 0
    np.testing.assert_allclose(frame.bev[5][covered], 10.0 / 40.0)
    assert not frame.bev[5][~covered].any() and not frame.bev[6].any()


def test_spec_from_an_env_config_keeps_the_raster_keys_and_gives_the_frame_shape() -> None:
    observation = {"type": "ignored", "rows": 48, "velocity_channels": True}
    spec = RasterSpec.from_config(observation)
    assert spec == RasterSpec(rows=48, velocity_channels=True)
    assert spec.shape == (7, 48, 64) and RasterSpec().shape == (5, 64, 64)


@pytest.mark.parametrize("observation", [None, {"rows": 48}, {"velocity_channels": False}])
def test_spec_from_an_env_config_is_the_raster_that_env_draws(observation) -> None:
    env = make_env("rawmpc/highway-v0", {} if observation is None else {"observation": observation})
    drawn = env.observation_space["bev"].shape
    assert RasterSpec.from_config(observation or {}).shape == drawn
    assert RasterSpec.from_config({}) == DEFAULT_SENSOR and DEFAULT_SENSOR.shape == (7, 64, 64)
    env.close()


@pytest.mark.parametrize("bad", [{"rows": 0}, {"resolution": -1.0}, {"ahead": 100.0}])
def test_bad_raster_spec_is_rejected(bad) -> None:
    with pytest.raises(ValueError):
        RasterSpec(**bad)
