"""The constant-velocity traffic check of predicted ego paths: known answers on drawn frames (a
stopped car ahead, one at the ego's speed, one closing from behind, a lane change into a car
alongside), agreement with the simulator when its traffic holds speed and heading, and a
predictor that only ever raises the vehicle-collision event."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE, preset, straight_path

from rawmpc_lit.env import make_env
from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.env.raster import BEV_CHANNELS, DEFAULT_SENSOR, VELOCITY_SCALE, RasterSpec
from rawmpc_lit.models.world_model import Prediction, WorldModel
from rawmpc_lit.planning.checked import CheckedPredictor, path_checks
from rawmpc_lit.planning.predictors import History, LearnedPredictor, OraclePredictor
from rawmpc_lit.planning.settings import planner_settings
from rawmpc_lit.planning.vehicle_check import VehicleCheck, vehicle_cells, vehicle_events

SPEC = RasterSpec(velocity_channels=True)  # 64 x 64 cells of 1 m, 40 m ahead, 24 m behind
VEHICLE = EVENT_TYPES.index("collision_vehicle")
STEP = 0.5  # [s] between predicted steps (2 Hz)


def drawn_car(forward: tuple[float, float], right: tuple[float, float], relative: float):
    """``(1, C, 64, 64)``: one car covering ``forward`` x ``right`` [m] of the ego frame, moving
    ``relative`` m/s faster than the ego, straight ahead."""
    bev = torch.zeros(1, len(SPEC.channels), SPEC.rows, SPEC.cols)
    f = SPEC.ahead - (torch.arange(SPEC.rows) + 0.5) * SPEC.resolution
    r = -SPEC.cols * SPEC.resolution / 2 + (torch.arange(SPEC.cols) + 0.5) * SPEC.resolution
    f, r = torch.meshgrid(f, r, indexing="ij")
    car = (f > forward[0]) & (f < forward[1]) & (r > right[0]) & (r < right[1])
    bev[0, BEV_CHANNELS.index("vehicles")] = car.float()
    bev[0, SPEC.channels.index("velocity_forward")] = car.float() * relative / VELOCITY_SCALE
    return bev


def test_a_stopped_car_ahead_is_met_while_the_footprints_overlap() -> None:
    """Cells 18.5-21.5 m ahead, the ego at 10 m/s (5 m a step): some cell lies within 2.5 m +
    half a cell of the ego's centre for centres in [15.5, 24.5] m, which the sub-steps of steps
    3 (16.25 m) and 4 (21.25 m) reach and those of step 2 (up to 15 m) do not."""
    bev = drawn_car((18.0, 22.0), (-1.0, 1.0), relative=-10.0)
    hit = vehicle_events(bev, torch.tensor([10.0]), *straight_path(5.0, 0.0), SPEC, STEP)
    assert hit[0, 0].tolist() == [0.0, 0.0, 0.0, 1.0, 1.0, 0.0]


def test_a_car_ahead_at_the_egos_speed_is_never_met() -> None:
    bev = drawn_car((8.0, 13.0), (-1.0, 1.0), relative=0.0)  # 8 m ahead, holding its gap
    assert (
        vehicle_events(bev, torch.tensor([10.0]), *straight_path(5.0, 0.0), SPEC, STEP).max() == 0.0
    )


def test_a_car_ahead_that_brakes_is_met_when_the_check_lets_it_brake() -> None:
    """The car of the test above, 8.5-12.5 m ahead at the ego's 10 m/s, braking at 4 m/s²: it
    closes 2 t² m until it stops at 2.5 s (12.5 m on) and 10 t - 12.5 m after. Its rear cell is
    within 3 m of the ego's centre from 5.5 m closed (1.66 s: step 3) and its front cell until
    15.5 m closed (2.8 s: step 5)."""
    bev = drawn_car((8.0, 13.0), (-1.0, 1.0), relative=0.0)
    path = straight_path(5.0, 0.0)
    hit = vehicle_events(bev, torch.tensor([10.0]), *path, SPEC, STEP, braking=4.0)
    assert hit[0, 0].tolist() == [0.0, 0.0, 0.0, 1.0, 1.0, 1.0]
    assert vehicle_events(bev, torch.tensor([10.0]), *path, SPEC, STEP, braking=0.0).max() == 0
    with pytest.raises(ValueError, match=">= 0"):
        vehicle_events(bev, torch.tensor([10.0]), *path, SPEC, STEP, braking=-1.0)


def test_braking_leaves_the_cars_behind_at_constant_velocity() -> None:
    """The car closing from behind (next test) is met at the same steps whether or not the
    check lets the cars ahead brake: only cells ahead of the ego brake."""
    bev = drawn_car((-18.0, -13.0), (-1.0, 1.0), relative=10.0)
    path = straight_path(0.0, 0.0)
    plain = vehicle_events(bev, torch.tensor([0.0]), *path, SPEC, STEP)
    braked = vehicle_events(bev, torch.tensor([0.0]), *path, SPEC, STEP, braking=6.0)
    assert braked.tolist() == plain.tolist() and plain.max() == 1.0


def test_a_car_closing_from_behind_meets_a_stopped_ego() -> None:
    """Its cells at -17.5 to -13.5 m, 10 m/s: one lies within 3 m of the ego's centre from
    1.05 s (after step 1's last sub-step, 1.0 s) to 2.05 s, when it has passed through (the
    check does not stop it): steps 2 and 3."""
    bev = drawn_car((-18.0, -13.0), (-1.0, 1.0), relative=10.0)
    hit = vehicle_events(bev, torch.tensor([0.0]), *straight_path(0.0, 0.0), SPEC, STEP)
    assert hit[0, 0].tolist() == [0.0, 0.0, 1.0, 1.0, 0.0, 0.0]


def test_a_lane_change_into_a_car_alongside_is_met_and_keeping_the_lane_is_not() -> None:
    """A car alongside in the right lane (cells 3.5 and 4.5 m right) at the ego's speed: the
    ego drifting 1.2 m right a step is within 1.5 m of them from 2.0 m to 6.0 m right: from
    step 1 (its sub-steps 1.5 to 2.4 m) to step 4 (its last sub-step 6.0 m)."""
    bev = drawn_car((-3.0, 3.0), (3.0, 5.0), relative=0.0)
    speed = torch.tensor([10.0])
    assert vehicle_events(bev, speed, *straight_path(5.0, 0.0), SPEC, STEP).max() == 0.0
    hit = vehicle_events(bev, speed, *straight_path(5.0, 1.2), SPEC, STEP)
    assert hit[0, 0].tolist() == [0.0, 1.0, 1.0, 1.0, 1.0, 0.0]


def test_vehicle_cells_read_positions_and_absolute_velocities() -> None:
    bev = torch.cat(
        [
            drawn_car((18.0, 22.0), (-1.0, 1.0), relative=-10.0),
            torch.zeros(1, len(SPEC.channels), SPEC.rows, SPEC.cols),  # an empty road
        ]
    )
    position, velocity, held = vehicle_cells(bev, torch.tensor([25.0, 25.0]), SPEC)
    assert held.sum(-1).tolist() == [8, 0]  # 4 cells long, 2 wide; nothing in the second
    cells = held[0]
    assert set(position[0, cells, 0].tolist()) == {18.5, 19.5, 20.5, 21.5}
    assert set(position[0, cells, 1].tolist()) == {-0.5, 0.5}
    torch.testing.assert_close(velocity[0, cells], torch.tensor([[15.0, 0.0]]).expand(8, 2))
    empty = vehicle_events(bev[1:], torch.tensor([25.0]), *straight_path(5.0, 0.0), SPEC, STEP)
    assert empty.max() == 0.0


def frozen_traffic_rollout(
    env, seed: int, plans: np.ndarray, acceleration: float, brakings: tuple[float, ...] = (0.0,)
):
    """``env``'s route of ``seed`` after three cruising steps, every other vehicle then held at
    ``acceleration`` [m/s²] without steering: the simulator's own rollout of ``plans`` ``(N, H,
    3)`` (``OraclePredictor``) and, per value of ``brakings``, the check's flags ``(1, N, H)``."""
    obs, _ = env.reset(seed=seed)
    for _ in range(3):
        obs, *_ = env.step(np.array([0.0, 0.3, 0.0], np.float32))
    for vehicle in env.unwrapped.road.vehicles:
        if vehicle is not env.unwrapped.vehicle:
            vehicle.act = lambda action=None: None
            vehicle.action = {"steering": 0.0, "acceleration": acceleration}
    prediction = OraclePredictor().predict_candidates(env, torch.from_numpy(plans)[None])
    spec = RasterSpec.from_config(env.unwrapped.config["observation"])
    hits = {
        braking: vehicle_events(
            torch.from_numpy(obs["bev"])[None],
            torch.tensor([float(obs["ego"][0])]),
            prediction.displacement,
            prediction.heading_change,
            spec,
            1.0 / env.unwrapped.config["policy_frequency"],
            braking=braking,
        )
        for braking in brakings
    }
    return prediction, hits


def test_the_check_agrees_with_the_simulator_when_its_traffic_holds_speed_and_heading() -> None:
    """Highway traffic frozen to constant velocity (no IDM or lane changes), candidates rolled
    out in the simulator itself: every step the check flags first is the step the simulator's
    first vehicle collision happens, and every collision whose ego position lies in view is
    flagged."""
    env = make_env("rawmpc/highway-v0", {})
    spec = RasterSpec.from_config(env.unwrapped.config["observation"])
    plans = np.zeros((6, 10, 3), np.float32)
    # Cruise, full brake, full throttle, drift right, drift left, soft brake: held 10 steps.
    plans[:] = np.array(
        [[0, 0.3, 0], [0, 0, 1], [0, 1, 0], [0.03, 0.3, 0], [-0.03, 0.3, 0], [0, 0, 0.3]]
    )[:, None]
    flagged = collisions = 0
    for seed in range(8):
        prediction, hits = frozen_traffic_rollout(env, seed, plans, acceleration=0.0)
        hit = hits[0.0]
        for i in range(len(plans)):
            simulated = torch.nonzero(prediction.events[0, i, :, VEHICLE] > 0).flatten()
            checked = torch.nonzero(hit[0, i]).flatten()
            if len(checked):
                assert len(simulated) and checked[0] == simulated[0], (seed, i)
                flagged += 1
            if len(simulated):
                collisions += 1
                if prediction.displacement[0, i, simulated[0], 0] < spec.ahead - 2.5:
                    assert len(checked), (seed, i)
    env.close()
    assert flagged >= 10 and collisions > flagged  # some collisions lie beyond the view


def test_the_braking_check_foresees_the_collisions_of_traffic_that_brakes() -> None:
    """The simulator's traffic frozen to braking at 3 m/s² (none stops within the horizon),
    the collisions whose ego position lies in view: with ``braking=3`` the check flags at least
    three in four at their step or before it, at constant velocity (``braking=0``) at most half.
    (The ones it misses here are corners clipped during a lane change, which the simulator's
    rotated rectangles meet and the footprint over 1 m cells does not.)"""
    env = make_env("rawmpc/highway-v0", {})
    spec = RasterSpec.from_config(env.unwrapped.config["observation"])
    plans = np.zeros((5, 10, 3), np.float32)
    plans[:] = np.array([[0, 0.3, 0], [0, 0.6, 0], [0, 1, 0], [0.03, 0.6, 0], [-0.03, 0.6, 0]])[
        :, None
    ]
    missed = {0.0: 0, 3.0: 0}
    collisions = 0
    for seed in range(12):
        prediction, hits = frozen_traffic_rollout(env, seed, plans, -3.0, tuple(missed))
        for i in range(len(plans)):
            simulated = torch.nonzero(prediction.events[0, i, :, VEHICLE] > 0).flatten()
            if not len(simulated) or prediction.displacement[0, i, simulated[0], 0] >= (
                spec.ahead - 2.5
            ):
                continue
            collisions += 1
            for braking, hit in hits.items():
                checked = torch.nonzero(hit[0, i, : simulated[0] + 1]).flatten()
                missed[braking] += not len(checked)
    env.close()
    assert collisions >= 8
    assert missed[3.0] <= collisions / 4 and missed[0.0] >= collisions / 2


def test_the_checked_predictor_only_raises_the_vehicle_collision_event() -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    inner = LearnedPredictor(model)
    checked = CheckedPredictor(inner, [VehicleCheck(DEFAULT_SENSOR, STEP)])
    h = model.cfg.history
    history = History(torch.rand(2, h, *BEV_SHAPE), torch.randn(2, h, 7), torch.rand(2, h - 1, 3))
    history.bev[:, -1, BEV_CHANNELS.index("vehicles")] = 1.0  # vehicles all over the view
    candidates = torch.rand(2, 4, 3, 3)
    plain = inner.predict_candidates(history, candidates)
    raised = checked.predict_candidates(history, candidates)
    others = [j for j in range(len(EVENT_TYPES)) if j != VEHICLE]
    torch.testing.assert_close(raised.events[..., others], plain.events[..., others])
    torch.testing.assert_close(raised.displacement, plain.displacement)
    near = plain.displacement.abs().amax(-1) < 20.0  # the predicted pose lies in view
    assert near.any() and (raised.events[..., VEHICLE][near] == 1.0).all()
    with pytest.raises(ValueError, match="step_seconds"):
        VehicleCheck(DEFAULT_SENSOR, 0.0)
    with pytest.raises(ValueError, match="velocity channels"):
        VehicleCheck(RasterSpec(), STEP)  # a sensor without them


def test_the_clearance_meets_a_stopped_car_the_path_passes_too_close() -> None:
    """A stopped car beside the path, its cells' centres 2.5 and 3.5 m right and 9.5-12.5 m
    ahead (its edge between 1.5 and 2.5 m right), and the ego 0.6 m right of its lane's centre,
    its own edge at 1.6 m: they may touch. Its nearest cells lie 1.9 m across, beyond the 1.5 m
    (half the width and half a cell) the check reaches without a clearance and within the
    2.0 m it reaches with 0.5 m: at the second step (centres 6.25-10 m, within 3.5 m of 9.5) and
    the third (11.25-15 m), not the fourth (from 16.25 m). Along the path too: a stopped car
    ahead in the ego's lane (cells 18.5-21.5 m) lies beyond the 3 m the check reaches from a
    step that ends at 15.25 m, and within the 3.5 m it reaches with 0.5 m."""
    bev = drawn_car((9.0, 13.0), (2.0, 4.0), relative=-10.0)
    displacement, heading = straight_path(5.0, 0.0)
    displacement = displacement + torch.tensor([0.0, 0.6])
    speed = torch.tensor([10.0])
    assert vehicle_events(bev, speed, displacement, heading, SPEC, STEP).max() == 0.0
    hit = vehicle_events(bev, speed, displacement, heading, SPEC, STEP, clearance=0.5)
    assert hit[0, 0].tolist() == [0.0, 1.0, 1.0, 0.0, 0.0, 0.0]
    ahead = drawn_car((18.0, 22.0), (-1.0, 1.0), relative=-10.0)
    short = straight_path(15.25, 0.0, steps=1)
    assert vehicle_events(ahead, speed, *short, SPEC, STEP).tolist() == [[[0.0]]]
    assert vehicle_events(ahead, speed, *short, SPEC, STEP, clearance=0.5).tolist() == [[[1.0]]]
    with pytest.raises(ValueError, match=">= 0"):
        vehicle_events(bev, speed, displacement, heading, SPEC, STEP, clearance=-0.5)
    with pytest.raises(ValueError, match=r"planner\.check_clearance"):
        VehicleCheck(SPEC, STEP, clearance=-0.5)


def test_the_planners_clearance_reaches_both_checks() -> None:
    """``path_checks`` of a planner config with both checks: ``check_clearance`` 0.5 meets the
    car of the test above and reads the barrier 1.5 m right fully (the map check's test); 0
    misses the car and reads the barrier half covered; a negative one names the option."""
    bev = drawn_car((9.0, 13.0), (2.0, 4.0), relative=-10.0)
    bev[0, BEV_CHANNELS.index("road")] = 1.0
    bev[0, BEV_CHANNELS.index("obstacles")] = drawn_car((18.0, 26.0), (1.0, 3.0), 0.0)[
        0, BEV_CHANNELS.index("vehicles")
    ]
    displacement, heading = straight_path(5.0, 0.0)
    moved = displacement + torch.tensor([0.0, 0.6])
    context = History(
        bev[:, None], torch.tensor([[[10.0, 0, 0, 0, 0, 0, 0]]]), torch.zeros(1, 0, 3)
    )

    def found(clearance: float) -> dict[str, float]:
        planner = planner_settings(
            {}, map_check=True, vehicle_check=True, check_clearance=clearance
        )
        out: dict[str, float] = {}
        for check in path_checks(planner, SPEC, STEP):
            for path, name in ((moved, "collision_vehicle"), (displacement, "collision_static")):
                events = check(context, Prediction(None, path, None, heading))
                if name in events:
                    out[name] = float(events[name].max())
        return out

    assert found(0.0) == {"collision_vehicle": 0.0, "collision_static": 0.5}
    assert found(0.5) == {"collision_vehicle": 1.0, "collision_static": 1.0}
    with pytest.raises(ValueError, match=r"planner\.check_clearance"):
        path_checks(planner_settings({}, map_check=True, check_clearance=-1.0), SPEC, STEP)
