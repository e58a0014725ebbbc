"""The collision probe: it finds the collided routes of an evaluation, replays a route exactly as
it was driven (and refuses one that departs), and labels, before a barrier hit, the candidates
that could still escape it."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from helpers import preset
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from rawmpc_lit.agents.rawmpc import PlanningAgent, random_proposals
from rawmpc_lit.env import make_env
from rawmpc_lit.eval import runner
from rawmpc_lit.eval.crashes import (
    KINDS,
    MANOEUVRES,
    Collision,
    collided_routes,
    collision_kind,
    describe_collision,
    main,
    manoeuvre,
    manoeuvre_counts,
    probe_before_collision,
    relative_kind,
    scores,
    traffic_snapshot,
)
from rawmpc_lit.eval.routes import RouteTrajectory, drive_route
from rawmpc_lit.models import WorldModel
from rawmpc_lit.paths import CONFIG_DIR

WEIGHTS = {"collision_vehicle": 30.0, "collision_static": 30.0, "off_road": 10.0}
WEIGHTS["rule_violation"] = 15.0
HORIZON = 4
THROTTLE, BRAKE = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])


def trajectory(termination: str | None, steps: int = 3) -> RouteTrajectory:
    return RouteTrajectory(
        frames=np.zeros((5 * steps + 1, 5)),
        progress=np.zeros(steps + 1),
        events=np.zeros((steps + 1, 4), dtype=bool),
        actions=np.full((steps, 3), 0.5, dtype=np.float32),
        route_length=100.0,
        termination=termination,
        frame_dt=0.1,
    )


def test_collided_routes_lists_the_routes_that_ended_in_a_collision(tmp_path) -> None:
    with pytest.raises(FileNotFoundError, match="no saved route"):
        collided_routes(tmp_path)
    saved = tmp_path / "trajectories"
    for name, termination in [
        ("construction_zone_10000", "collision"),
        ("construction_zone_10001", "off_road"),
        ("construction_zone_10002", None),
        ("highway_10003", "collision"),
    ]:
        trajectory(termination, steps=4).save(saved / f"{name}.npz")
    found = collided_routes(tmp_path)
    assert [(scenario, seed) for scenario, seed, _ in found] == [
        ("construction_zone", 10000),
        ("highway", 10003),
    ]
    assert found[0][2].shape == (4, 3)
    only = collided_routes(tmp_path, ["construction_zone"])
    assert [(scenario, seed) for scenario, seed, _ in only] == [("construction_zone", 10000)]


def straight_agent(horizon: int = HORIZON, **kwargs) -> PlanningAgent:
    """Executes its first candidate, full throttle down the lane; the other brakes fully."""
    candidates = torch.from_numpy(
        np.stack([np.tile(THROTTLE, (horizon, 1)), np.tile(BRAKE, (horizon, 1))])
    )
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    return PlanningAgent(
        model,
        lambda obs: candidates[None].float().clone(),
        WEIGHTS,
        horizon,
        2,
        action_selection=False,
        **kwargs,
    )


@pytest.fixture(scope="module")
def barrier_hit():
    """A construction-zone route whose barriers the straight agent hits after 8+ steps."""
    env = make_env("rawmpc/construction-zone-v0", {"vehicles_count": 0, "record_frames": True})
    for seed in range(20):
        route = drive_route(straight_agent(), env, seed)
        if route.termination == "collision" and len(route.actions) >= 8:
            yield env, seed, route.actions
            env.close()
            return
    raise RuntimeError("no route of the straight agent hits the barriers late enough")


def test_before_a_barrier_hit_only_braking_early_escapes(barrier_hit) -> None:
    env, seed, actions = barrier_hit
    replay = probe_before_collision(
        straight_agent(), env, seed, actions, [1, 4, 99], random_proposals(3, HORIZON), WEIGHTS
    )
    probes = replay.probes
    assert len(replay.traffic) == len(actions)  # the road at the start of every step
    assert sorted(probes) == [1, 4]  # 99 steps before the collision is before the route's start
    last, early = probes[1]["proposals"], probes[4]["proposals"]
    # Half a second before the hit at speed, neither full throttle nor full braking (8 m/s²)
    # avoids it; two seconds before, braking stops short of the barriers.
    assert last.collides.tolist() == [True, True]
    assert early.collides.tolist() == [True, False]
    both = probes[4]["both"]
    assert both.collides.shape == (5,) and both.collides[:2].tolist() == [True, False]
    out = scores([probes[1], probes[4]])
    assert out["proposals"]["states"] == 2
    assert out["proposals"]["any_collision_free"] == 0.5
    assert out["proposals"]["first_collides"] == 1.0
    assert out["proposals"]["oracle_argmin_collides"] == 0.5  # the simulator's pick brakes early
    assert scores([]) is None


def test_where_the_other_vehicle_lies_names_the_collision() -> None:
    assert relative_kind(np.array([6.0, 0.5]), 0.0, 2.0) == "front"
    assert relative_kind(np.array([-6.0, -1.9]), 0.0, 2.0) == "rear"
    assert relative_kind(np.array([1.0, 2.5]), 0.0, 2.0) == "side"
    assert relative_kind(np.array([-1.0, -2.0]), 0.0, 2.0) == "side"  # overlap is exclusive
    # Heading north (+y): ahead is +y, and +x is beside it.
    assert relative_kind(np.array([0.3, 5.0]), np.pi / 2, 2.0) == "front"
    assert relative_kind(np.array([0.0, -5.0]), np.pi / 2, 2.0) == "rear"
    assert relative_kind(np.array([5.0, 0.0]), np.pi / 2, 2.0) == "side"


def test_a_barrier_hit_is_a_static_collision(barrier_hit) -> None:
    env, seed, actions = barrier_hit
    replay = probe_before_collision(
        straight_agent(), env, seed, actions, [1], random_proposals(3, HORIZON), WEIGHTS
    )
    assert collision_kind(env)[0] == "static"
    # Full throttle down its lane: the ego neither braked nor changed lane, and a barrier has
    # no manoeuvre.
    assert describe_collision(env, replay.traffic, 2, 2.0) == Collision("static", None, "steady")
    env.reset(seed=seed)
    with pytest.raises(ValueError, match="not collided"):
        collision_kind(env)


def test_the_state_one_step_before_is_the_one_whose_next_step_collides(barrier_hit) -> None:
    env, seed, actions = barrier_hit
    one_step = straight_agent(horizon=1)  # its candidates: one step of throttle, one of braking
    probes = probe_before_collision(
        one_step, env, seed, actions, [1, 2], random_proposals(3, 1), WEIGHTS
    ).probes
    assert probes[1]["proposals"].collides[0]  # the step the route collided on
    assert not probes[2]["proposals"].collides[0]  # the step before it did not collide


def test_a_replay_that_departs_from_the_saved_route_is_refused(barrier_hit) -> None:
    env, seed, actions = barrier_hit
    source = random_proposals(3, HORIZON)
    other = actions.copy()
    other[2] = BRAKE
    with pytest.raises(ValueError, match="departs from the saved trajectory at step 2"):
        probe_before_collision(straight_agent(), env, seed, other, [1], source, WEIGHTS)
    with pytest.raises(ValueError, match="not a collision"):
        probe_before_collision(straight_agent(), env, seed, actions[:-3], [1], source, WEIGHTS)
    with pytest.raises(ValueError, match="replan_every=1"):
        probe_before_collision(
            straight_agent(replan_every=2), env, seed, actions, [1], source, WEIGHTS
        )
    with pytest.raises(ValueError, match=">= 1"):
        probe_before_collision(straight_agent(), env, seed, actions, [0], source, WEIGHTS)


def test_a_manoeuvre_is_a_lane_change_a_braking_or_neither() -> None:
    lane, other = ("a", "b", 0), ("a", "b", 1)
    assert manoeuvre([(20.0, lane, lane), (18.0, lane, lane)], 1.0, 2.0) == "braking"  # 2 m/s²
    assert manoeuvre([(20.0, lane, lane), (18.1, lane, lane)], 1.0, 2.0) == "steady"
    assert manoeuvre([(20.0, lane, lane), (19.0, lane, lane), (18.0, lane, lane)], 0.5, 2.0) == (
        "braking"  # 2 m/s over 0.5 s
    )
    assert manoeuvre([(20.0, lane, lane), (22.0, other, other)], 1.0, 2.0) == "lane_change"
    assert manoeuvre([(20.0, lane, lane), (10.0, lane, other)], 1.0, 2.0) == "lane_change"
    with pytest.raises(ValueError, match="two or more"):
        manoeuvre([(20.0, lane, lane)], 1.0, 2.0)


@pytest.mark.parametrize(("acceleration", "expected"), [(-4.0, "braking"), (0.0, "steady")])
def test_a_rear_end_collision_reads_whether_the_vehicle_ahead_braked(
    acceleration: float, expected: str
) -> None:
    """A slower vehicle placed ahead in the ego's lane, braking at 4 m/s² or holding its
    speed, and the ego at full throttle behind it: it hits the vehicle in front, and the
    partner's manoeuvre is what that vehicle did."""
    from highway_env.vehicle.kinematics import Vehicle

    env = make_env("rawmpc/highway-v0", {"vehicles_count": 0})
    env.reset(seed=0)
    scenario = env.unwrapped
    ego = scenario.vehicle
    lane = scenario.road.network.get_lane(ego.lane_index)
    along, _ = lane.local_coordinates(ego.position)
    lead = Vehicle(scenario.road, lane.position(along + 25.0, 0.0), lane.heading_at(along + 25.0))
    lead.speed = max(ego.speed - 5.0, 8.0)
    lead.act({"steering": 0.0, "acceleration": acceleration})
    scenario.road.vehicles.append(lead)
    traffic = []
    for _ in range(40):
        traffic.append(traffic_snapshot(scenario.road))
        env.step(THROTTLE)
        if ego.crashed:
            break
    assert ego.crashed, "the ego never reached the vehicle ahead"
    assert describe_collision(env, traffic, 2, 2.0) == Collision("front", expected, "steady")
    with pytest.raises(ValueError, match=">= 1"):
        describe_collision(env, traffic, 0, 2.0)
    env.close()


def test_manoeuvre_counts_are_per_kind_and_sum_to_the_collisions() -> None:
    collisions = [
        Collision("front", "braking", "steady"),
        Collision("front", "braking", "lane_change"),
        Collision("side", "lane_change", "steady"),
        Collision("static", None, "braking"),
    ]
    partners = manoeuvre_counts(collisions, "partner")
    assert sorted(partners) == ["front", "rear", "side"]  # a static partner does nothing
    assert partners["front"] == {"lane_change": 0, "braking": 2, "steady": 0}
    assert partners["side"]["lane_change"] == 1
    egos = manoeuvre_counts(collisions, "ego")
    assert sum(n for kind in egos.values() for n in kind.values()) == len(collisions)
    assert egos["static"]["braking"] == 1 and egos["front"]["lane_change"] == 1
    assert list(egos["rear"]) == list(MANOEUVRES)


def build_straight(cfg, run_dir) -> PlanningAgent:
    """``agent.build`` of the command's test: the straight agent, whatever the run."""
    return straight_agent()


def test_the_command_replays_every_collision_of_an_evaluation(tmp_path, capsys) -> None:
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            config_name="evaluate",
            overrides=[
                "scale=smoke",
                f"agent.build={__name__}.build_straight",
                f"planner.horizon={HORIZON}",
                "planner.num_candidates=2",
                f"run_dir={tmp_path / 'run'}",
            ],
        )
    # The benchmark's own route tasks, as its workers run them.
    eval_dir = tmp_path / "eval"
    eval_dir.mkdir()
    OmegaConf.save(cfg, eval_dir / "config.yaml")
    for seed in range(3):
        agent = runner.build_agent(cfg, None, seed)
        env = runner.scenario_env(cfg, "construction_zone", agent.env_config, expert=False)
        drive_route(agent, env, seed).save(
            eval_dir / "trajectories" / f"construction_zone_{seed}.npz"
        )
    collided = collided_routes(eval_dir)
    assert collided, "no route of the straight agent collided: the test has nothing to replay"
    out = tmp_path / "crashes.json"
    with pytest.raises(SystemExit):  # the evaluated run is not there
        main(["--eval", str(eval_dir)])
    (tmp_path / "run").mkdir()
    (eval_dir / "trajectories" / "construction_zone_9.npz.partial.npz").write_bytes(b"cut")
    assert main(["--eval", str(eval_dir), "--before", "1", "99", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    last = result["pooled"]["1"]
    assert last["proposals"]["states"] == len(collided)  # every collision replayed and probed
    assert last["proposals"]["first_collides"] == 1.0  # the plan it executed ran into it
    assert result["pooled"]["99"] is None  # no route collided 99 steps after its start
    assert result["over_runs"]["1"]["proposals"]["first_collides"][0] == 1.0
    kinds = result["kinds"][str(eval_dir)]  # what each replayed collision hit, once each
    assert sorted(kinds) == sorted(KINDS) and sum(kinds.values()) == len(collided)
    assert result["kinds"]["pooled"] == kinds
    egos = result["ego_manoeuvres"]["pooled"]  # one manoeuvre of the ego per collision
    assert sum(n for kind in egos.values() for n in kind.values()) == len(collided)
    assert sum(result["manoeuvres"]["pooled"]["front"].values()) == kinds["front"]
    assert capsys.readouterr().out.endswith(out.read_text())
