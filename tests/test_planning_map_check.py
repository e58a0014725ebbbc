"""The static-map check of predicted ego paths: known answers on a drawn map (a barrier, a road's
edge, a fast step over the barrier, a path out of view), agreement with the simulator on a real
construction-zone frame, and a predictor that only ever raises the two static events."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE, preset, straight_path

from rawmpc_lit.env import make_env
from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.env.raster import BEV_CHANNELS, DEFAULT_SENSOR, RasterSpec
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.checked import CheckedPredictor
from rawmpc_lit.planning.map_check import (
    StaticMapCheck,
    footprint_points,
    interpolate_poses,
    map_events,
)
from rawmpc_lit.planning.predictors import History, LearnedPredictor, OraclePredictor

SPEC = RasterSpec(velocity_channels=True)  # 64 x 64 cells of 1 m, 40 m ahead, 24 m behind
STATIC, OFF_ROAD = EVENT_TYPES.index("collision_static"), EVENT_TYPES.index("off_road")


def cell_centres() -> tuple[torch.Tensor, torch.Tensor]:
    """``(64, 64)`` each: the forward and right coordinates [m] of every cell's centre."""
    forward = SPEC.ahead - (torch.arange(SPEC.rows) + 0.5) * SPEC.resolution
    right = -SPEC.cols * SPEC.resolution / 2 + (torch.arange(SPEC.cols) + 0.5) * SPEC.resolution
    return torch.meshgrid(forward, right, indexing="ij")


def drawn_map() -> torch.Tensor:
    """``(1, C, 64, 64)``: road 8 m either side of the ego, a 2 m barrier 20-22 m ahead in its
    lane (|right| < 1 m)."""
    bev = torch.zeros(1, len(SPEC.channels), SPEC.rows, SPEC.cols)
    f, r = cell_centres()
    bev[0, BEV_CHANNELS.index("road")] = (r.abs() < 8.0).float()
    bev[0, BEV_CHANNELS.index("obstacles")] = ((f > 20.0) & (f < 22.0) & (r.abs() < 1.0)).float()
    return bev


def test_footprint_points_turn_with_the_heading() -> None:
    straight = footprint_points(torch.tensor([10.0, 2.0]), torch.tensor(0.0))
    assert straight.shape == (15, 2)
    assert straight[:, 0].min() == 7.5 and straight[:, 0].max() == 12.5  # 5 m long
    assert straight[:, 1].min() == 1.0 and straight[:, 1].max() == 3.0  # 2 m wide
    turned = footprint_points(torch.tensor([0.0, 0.0]), torch.tensor(math.pi / 2))  # facing right
    torch.testing.assert_close(turned[:, 1].max(), torch.tensor(2.5))
    torch.testing.assert_close(turned[:, 0].max(), torch.tensor(1.0))
    # Turned 45 degrees to the right, the front of the car lies to the right of its centre.
    half_right = footprint_points(torch.tensor([0.0, 0.0]), torch.tensor(math.pi / 4))
    front = half_right[half_right[:, 0].argmax()]
    assert front[1] > 0.5


def test_poses_between_steps_are_interpolated_from_the_origin() -> None:
    positions, headings = interpolate_poses(
        torch.tensor([[4.0, 0.0], [8.0, 4.0]]), torch.tensor([0.0, 0.4]), substeps=4
    )
    assert positions.shape == (2, 4, 2) and headings.shape == (2, 4)
    torch.testing.assert_close(positions[0, :, 0], torch.tensor([1.0, 2.0, 3.0, 4.0]))
    torch.testing.assert_close(positions[1, -1], torch.tensor([8.0, 4.0]))
    torch.testing.assert_close(headings[1], torch.tensor([0.1, 0.2, 0.3, 0.4]))


def test_a_path_into_the_barrier_is_flagged_from_the_step_it_reaches_it() -> None:
    static, off_road = map_events(drawn_map(), *straight_path(5.0, 0.0), SPEC)
    # The front (2.5 m ahead of the centre) reaches 20 m at the 4th step (centre at 20 m); the
    # poses up to the 3rd step (centre at 15 m) end 2.5 m short.
    assert static[0, 0, :3].max() == 0.0
    assert static[0, 0, 3:5].min() == 1.0
    assert off_road.max() == 0.0
    beside, _ = map_events(drawn_map(), *straight_path(5.0, 0.5), SPEC)  # drifts 3 m right
    assert beside[0, 0, 3:5].max() < 1.0


def test_a_step_that_jumps_over_the_barrier_is_still_flagged() -> None:
    # 15 m steps: the poses of steps 1 and 2 (centres at 15 and 30 m) both clear the barrier,
    # the poses between them do not.
    static, _ = map_events(drawn_map(), *straight_path(15.0, 0.0, steps=2), SPEC)
    assert static[0, 0].tolist() == [0.0, 1.0]


def test_leaving_the_road_is_flagged_where_the_centre_leaves_it() -> None:
    _, off_road = map_events(
        drawn_map(), *straight_path(0.0, 3.0, steps=4), SPEC
    )  # 3 m right a step
    # Centres at 3 and 6 m are on the road (edge at 8 m), at 9 and 12 m off it.
    assert off_road[0, 0].tolist() == [0.0, 0.0, 1.0, 1.0]


def test_a_path_out_of_view_adds_nothing() -> None:
    bev = drawn_map()
    bev[0, BEV_CHANNELS.index("road")] = 0.0  # no road in view at all
    static, off_road = map_events(bev, *straight_path(50.0, 0.0, steps=3), SPEC)  # 50 m and beyond
    assert off_road[0, 0, 0] == 1.0  # the poses between the origin and 50 m are in view
    assert off_road[0, 0, 1:].max() == 0.0 and static[0, 0, 1:].max() == 0.0


def test_the_map_agrees_with_the_simulator_on_the_simulators_own_paths() -> None:
    """A construction zone with no traffic: for candidates rolled out in the simulator itself,
    a candidate the map flags with certainty does collide with the barriers or leave the road
    (precision 1), and straight on at speed into a barrier in view is flagged."""
    env = make_env("rawmpc/construction-zone-v0", {"vehicles_count": 0})
    spec = RasterSpec.from_config(env.unwrapped.config["observation"])
    rng = np.random.default_rng(0)
    flagged = {"static": 0, "off_road": 0}
    straight_hits = 0
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(30):
            steer = rng.uniform(-0.1, 0.1, size=(6, 1, 1))
            throttle = rng.uniform(0.0, 1.0, size=(6, 1, 1))
            plans = np.concatenate(
                [np.tile(steer, (1, 8, 1)), np.tile(throttle, (1, 8, 1)), np.zeros((6, 8, 1))],
                axis=-1,
            )
            plans[0] = [0.0, 1.0, 0.0]  # straight on, full throttle
            prediction = OraclePredictor().predict_candidates(
                env, torch.tensor(plans, dtype=torch.float32)[None]
            )
            static, off_road = map_events(
                torch.from_numpy(obs["bev"])[None],
                prediction.displacement,
                prediction.heading_change,
                spec,
            )
            events = prediction.events[0].bool()
            for name, checked, j in (("static", static, STATIC), ("off_road", off_road, OFF_ROAD)):
                sure = (checked[0] == 1.0).any(dim=-1)
                assert events[sure, :, j].any(dim=-1).all(), name
                flagged[name] += int(sure.sum())
            first = torch.nonzero(events[0, :, STATIC]).flatten()
            if len(first) and prediction.displacement[0, 0, first[0], 0] < spec.ahead - 2.5:
                assert static[0, 0, first[0]] > 0.0  # a hit within the view is seen
                straight_hits += 1
            obs, _, terminated, truncated, _ = env.step(np.array([0.0, 0.3, 0.0], np.float32))
            if terminated or truncated:
                break
    env.close()
    assert flagged["static"] > 0 and flagged["off_road"] > 0 and straight_hits > 0


def test_the_checked_predictor_only_raises_the_two_static_events() -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    inner = LearnedPredictor(model)
    checked = CheckedPredictor(inner, [StaticMapCheck(DEFAULT_SENSOR)])
    h = model.cfg.history
    history = History(torch.rand(2, h, *BEV_SHAPE), torch.randn(2, h, 7), torch.rand(2, h - 1, 3))
    history.bev[:, -1, BEV_CHANNELS.index("road")] = 0.0  # nothing of the view is road
    candidates = torch.rand(2, 4, 3, 3)
    plain = inner.predict_candidates(history, candidates)
    raised = checked.predict_candidates(history, candidates)
    assert (raised.events >= plain.events).all()
    others = [j for j in range(len(EVENT_TYPES)) if j not in (STATIC, OFF_ROAD)]
    torch.testing.assert_close(raised.events[..., others], plain.events[..., others])
    torch.testing.assert_close(raised.displacement, plain.displacement)
    near = plain.displacement.abs().amax(-1) < 20.0  # the predicted centre lies in view
    assert near.any() and (raised.events[..., OFF_ROAD][near] == 1.0).all()
    assert checked.model is model and checked.goal(history).shape == (2, 2)
    checked.masks = True
    assert inner.masks


def barrier_beside(nearest_centre: float) -> torch.Tensor:
    """``(1, C, 64, 64)``: road all over, a 2-cell-wide barrier 18-26 m ahead, its cells'
    centres ``nearest_centre`` and one more metre right of the ego's centre."""
    bev = torch.zeros(1, len(SPEC.channels), SPEC.rows, SPEC.cols)
    f, r = cell_centres()
    bev[0, BEV_CHANNELS.index("road")] = 1.0
    near = (r > nearest_centre - 0.5) & (r < nearest_centre + 1.5)
    bev[0, BEV_CHANNELS.index("obstacles")] = ((f > 18.0) & (f < 26.0) & near).float()
    return bev


def test_the_clearance_widens_the_footprint_the_map_is_read_under() -> None:
    """Straight on past a barrier beside the path: the footprint's right edge (1 m right of the
    centre) reads the cover at 1 m, the one widened by a clearance ``c`` at ``1 + c`` m,
    interpolated between the cell centres 1 m apart. Cells from 1.5 m: the barrier's edge lies
    between 0.5 and 1.5 m, so the car may graze it: half covered at the edge, fully at 1.5 m.
    Cells from 2.5 m: at least 0.5 m clear, which a clearance of 0.5 m keeps; one of 1 m reads
    half of it."""
    path = straight_path(5.0, 0.0)
    for nearest, clearance, cover in (
        (1.5, 0.0, 0.5),
        (1.5, 0.5, 1.0),
        (2.5, 0.0, 0.0),
        (2.5, 0.5, 0.0),
        (2.5, 1.0, 0.5),
    ):
        static, off_road = map_events(barrier_beside(nearest), *path, SPEC, clearance)
        torch.testing.assert_close(static.max(), torch.tensor(cover), msg=f"{nearest}, {clearance}")
        assert off_road.max() == 0.0  # the road is read under the centre only
    # Along the path too: straight on 17 m towards the barrier ahead (cells 20.5 and 21.5 m),
    # the front at 19.5 m reads nothing, widened by 0.5 m half of the cell at 20.5 m, by 1 m all.
    for clearance, cover in ((0.0, 0.0), (0.5, 0.5), (1.0, 1.0)):
        static, _ = map_events(drawn_map(), *straight_path(17.0, 0.0, steps=1), SPEC, clearance)
        torch.testing.assert_close(static[0, 0, 0], torch.tensor(cover), msg=f"ahead, {clearance}")
    wide = footprint_points(torch.zeros(2), torch.tensor(0.0), 6.0, 3.0)
    assert wide.shape == (6 * 4, 2)  # 1.2 m along and 1 m across: no 2 m barrier fits between
    with pytest.raises(ValueError, match=">= 0"):
        map_events(barrier_beside(1.5), *path, SPEC, -0.1)
    with pytest.raises(ValueError, match=r"planner\.check_clearance"):
        StaticMapCheck(SPEC, clearance=-0.1)
