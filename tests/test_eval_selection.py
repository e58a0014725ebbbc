"""The selection check: within-state AUROC and the per-source shares have known answers, and the
simulator's collision labels of a state's candidates are right."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import crash_env, preset

from rawmpc_lit.agents.rawmpc import (
    STOP_ACTION,
    PlanningAgent,
    joined_proposals,
    random_proposals,
    stop_proposal,
)
from rawmpc_lit.env.raster import DEFAULT_SENSOR
from rawmpc_lit.eval import selection
from rawmpc_lit.eval.selection import (
    SOURCES,
    Probe,
    joined,
    over_runs,
    probe_run,
    probe_state,
    source_scores,
    within_state_corr,
)
from rawmpc_lit.eval.selection import within_state_auroc as auroc
from rawmpc_lit.models import WorldModel
from rawmpc_lit.planning.checked import path_checks
from rawmpc_lit.planning.cost import CostBreakdown
from rawmpc_lit.planning.settings import planner_settings

WEIGHTS = {"collision_vehicle": 30.0, "collision_static": 30.0, "off_road": 10.0}
WEIGHTS["rule_violation"] = 15.0


def agent(horizon: int = 4, n: int = 3, **kwargs) -> PlanningAgent:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    return PlanningAgent(model, random_proposals(n, horizon), WEIGHTS, horizon, n, **kwargs)


def test_within_state_auroc_known_answers() -> None:
    bad = np.array([[True, False, False]])
    assert auroc(np.array([[0.9, 0.1, 0.2]]), bad) == 1.0
    assert auroc(np.array([[0.0, 0.1, 0.2]]), bad) == 0.0
    assert auroc(np.array([[0.2, 0.1, 0.2]]), bad) == 0.75  # one win, one tie
    # Pairs never cross states: a state with only colliding candidates and one with none.
    assert np.isnan(auroc(np.array([[0.1, 0.1], [0.9, 0.9]]), np.array([[1, 1], [0, 0]], bool)))
    two = auroc(
        np.array([[0.9, 0.1, 0.2], [0.0, 0.5, 0.7]]), np.array([[1, 0, 0], [1, 1, 0]], bool)
    )
    assert two == pytest.approx((2 + 0) / 4)  # 2 of 2 pairs, then 0 of 2


def cost(total: list[list[float]], risk: list[list[float]]) -> CostBreakdown:
    total_, risk_ = torch.tensor(total), torch.tensor(risk, dtype=torch.float32)
    # An off-road term that ranks the other way: the collision risk leaves it out.
    terms = {"progress": total_ + 9 * risk_, "collision_vehicle": risk_, "off_road": -10 * risk_}
    terms["collision_static"] = 0 * risk_
    return CostBreakdown(total=total_, terms=terms, per_step={})


def test_source_scores_known_answers() -> None:
    collides = np.array([[True, False, False], [False, False, True], [False, False, False]])
    # The world model picks candidate 1, 2, 0; the simulator 1, 0, 2.
    predicted = cost(
        [[5.0, 1.0, 3.0], [4.0, 6.0, 2.0], [0.0, 1.0, 2.0]], [[9, 1, 2], [1, 2, 3], 3 * [0]]
    )
    true = cost(
        [[9.0, 1.0, 3.0], [1.0, 2.0, 9.0], [3.0, 2.0, 1.0]], [[9, 0, 0], [0, 0, 9], 3 * [0]]
    )
    # Forward: state 0 right, state 1 backwards, state 2 predicts no difference (left out);
    # sideways: state 0 predicts none, states 1 and 2 right.
    predicted_end = np.stack(
        [[[1, 0], [2, 0], [3, 0]], [[3, 1], [2, 2], [1, 3]], [[5, 0], [5, 1], [5, 0]]]
    ).astype(float)
    true_end = np.stack(
        [[[2, 1], [4, -1], [6, 0]], [[1, 1], [2, 2], [3, 3]], [[0, 0], [1, 2], [2, 0]]]
    ).astype(float)
    out = source_scores(Probe(predicted, true, collides, predicted_end, true_end))
    assert out["collision_rate"] == pytest.approx(2 / 9)
    assert out["first_collides"] == pytest.approx(1 / 3)
    assert out["argmin_collides"] == pytest.approx(1 / 3)  # state 1: candidate 2 collides
    assert out["oracle_argmin_collides"] == 0.0
    assert out["risk_auroc"] == pytest.approx((2 + 2) / 4)  # the collision terms rank both right
    assert out["cost_auroc"] == pytest.approx((2 + 0) / 4)  # state 1's cost ranks it wrong
    assert out["mixed_states"] == 2 and out["states"] == 3
    assert out["forward_corr"] == pytest.approx(0.0) and out["lateral_corr"] == pytest.approx(1.0)
    sd = np.std([1.0, 2.0, 3.0])  # of three values a step apart
    assert out["forward_spread"] == pytest.approx(2 * sd / 3)
    assert out["forward_spread_sim"] == pytest.approx((2 * sd + sd + sd) / 3)
    assert out["lateral_spread"] == pytest.approx((sd + np.std([0.0, 1.0, 0.0])) / 3)


def test_missed_escapes_count_only_the_states_a_collision_free_candidate_could_escape() -> None:
    collides = np.array([[True, True], [False, True], [False, False]])
    # The world model picks candidate 0, 1, 0: a colliding one in states 0 (no choice) and 1.
    predicted = cost([[1.0, 2.0], [3.0, 1.0], [0.0, 1.0]], [[0, 0], [0, 0], [0, 0]])
    ends = np.zeros((3, 2, 2))
    out = source_scores(Probe(predicted, predicted, collides, ends, ends))
    assert out["any_collision_free"] == pytest.approx(2 / 3)
    assert out["argmin_collides"] == pytest.approx(2 / 3)
    assert out["missed_escape"] == pytest.approx(1 / 2)  # state 1 of states 1 and 2
    trapped = source_scores(Probe(predicted, predicted, np.ones((3, 2), bool), ends, ends))
    assert trapped["any_collision_free"] == 0.0 and np.isnan(trapped["missed_escape"])


def test_within_state_corr_known_answers() -> None:
    assert within_state_corr(np.array([[1.0, 2.0, 4.0]]), np.array([[2.0, 4.0, 8.0]])) == 1.0
    assert within_state_corr(np.array([[1.0, 2.0]]), np.array([[5.0, 3.0]])) == -1.0
    assert np.isnan(within_state_corr(np.array([[1.0, 1.0]]), np.array([[0.0, 3.0]])))


def test_the_simulator_labels_the_candidate_that_runs_into_the_car_ahead() -> None:
    env = crash_env(gap=20.0)
    obs = env.unwrapped.observation_type.observe()  # the state with the car ahead in view
    info = {"time": 0.0}
    planner = agent(horizon=6)
    planner.act(obs, info)  # plans from this state: its context is the state's history
    throttle, brake = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    candidates = torch.from_numpy(np.stack([np.tile(throttle, (6, 1)), np.tile(brake, (6, 1))]))
    predicted, true, collides, predicted_end, true_end = probe_state(
        planner, env, candidates[None].float(), WEIGHTS
    )
    assert collides.tolist() == [True, False]
    assert predicted_end.shape == true_end.shape == (2, 2)
    assert true_end[0, 0] > true_end[1, 0] > 0  # full throttle ends further ahead than braking
    assert true.total.shape == predicted.total.shape == (1, 2)
    assert true.terms["collision_vehicle"][0, 0] > 0 and true.terms["collision_vehicle"][0, 1] == 0
    assert env.unwrapped.vehicle.crashed is False  # the live scenario is untouched
    # Scored with the collision as route-ending, the crash costs more and nothing else changes.
    ended = probe_state(planner, env, candidates[None].float(), WEIGHTS, ["collision_vehicle"])
    assert ended.collides.tolist() == [True, False]
    assert ended.true.terms["collision_vehicle"][0, 0] > true.terms["collision_vehicle"][0, 0]
    assert ended.true.total[0, 1] == pytest.approx(true.total[0, 1].item())


def test_scoring_terminal_events_take_the_override_else_the_planners() -> None:
    planner = {"terminal_events": ["collision_static"]}
    assert selection.scoring_terminal_events(None, planner) == ("collision_static",)
    assert selection.scoring_terminal_events([], planner) == ()
    assert selection.scoring_terminal_events(["off_road"], planner) == ("off_road",)


def test_probe_run_covers_every_probed_state_of_both_sources(highway, monkeypatch) -> None:
    """``probe_state`` stubbed with known probes: every second state of each route is probed
    once per source, with the agent's own candidates and the random source's, and each source's
    metrics are those of its probes (hand-computed below); "both" joins a state's two."""
    planner = agent()
    random_source = random_proposals(3, 4, seed=1)
    probed: list[tuple[int, str]] = []
    own = Probe(
        cost([[1.0, 0.0, 2.0]], [[0, 1, 0]]),  # the world model picks candidate 1, which collides
        cost([[0.0, 1.0, 2.0]], [[0, 1, 0]]),
        np.array([False, True, False]),
        np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]),
        np.array([[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]),
    )
    other = Probe(
        cost([[5.0, 6.0, 7.0]], [[1, 1, 1]]),  # every random candidate collides
        cost([[5.0, 6.0, 7.0]], [[1, 1, 1]]),
        np.array([True, True, True]),
        np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]),
        np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]]),
    )

    def stub(agent_, env, candidates, weights, terminal_events=()):
        assert agent_ is planner and weights is WEIGHTS and candidates.shape == (1, 3, 4, 3)
        mine = torch.equal(candidates, agent_.last_plan.candidates)
        probed.append((env.unwrapped.steps, "proposals" if mine else "random"))
        return own if mine else other

    monkeypatch.setattr(selection, "probe_state", stub)
    out = probe_run(
        planner, random_source, [highway], [0, 1], WEIGHTS, every=2, max_steps=4, progress=False
    )
    # Policy steps 0 and 2 of two routes (the env counts its simulation frames), each source once.
    config = highway.unwrapped.config
    frames = config["simulation_frequency"] // config["policy_frequency"]
    assert probed == [(k * frames, s) for _ in range(2) for k in (0, 2) for s in SOURCES[:2]]
    expected = {
        "proposals": {"collision_rate": 1 / 3, "first_collides": 0.0, "argmin_collides": 1.0},
        "random": {"collision_rate": 1.0, "first_collides": 1.0, "argmin_collides": 1.0},
        "both": {"collision_rate": 4 / 6, "first_collides": 0.0, "argmin_collides": 1.0},
    }
    for source, metrics in expected.items():
        assert out[source]["states"] == 4.0
        for name, value in metrics.items():
            assert out[source][name] == pytest.approx(value), (source, name)
    assert out["proposals"]["mixed_states"] == 4.0 and out["random"]["mixed_states"] == 0.0
    assert out["both"]["mixed_states"] == 4.0
    assert out["proposals"]["oracle_argmin_collides"] == 0.0  # the simulator's pick is free
    assert out["random"]["any_collision_free"] == 0.0 and np.isnan(out["random"]["missed_escape"])
    pooled = over_runs([out, out])
    assert pooled["random"]["states"] == [4.0, 4.0, 4.0]  # equal values: a zero-width interval
    runs = [{**out, "random": {**out["random"], "collision_rate": c}} for c in (0.0, 0.1)]
    spread = over_runs(runs)
    assert spread["random"]["collision_rate"][1] == 0.0  # clipped: a share is never below 0
    with pytest.raises(ValueError, match="replan_every=1"):
        probe_run(agent(replan_every=2), random_proposals(3, 4), [highway], [0], WEIGHTS)
    with pytest.raises(ValueError, match="must be >= 1"):
        probe_run(planner, random_proposals(3, 4), [highway], [0], WEIGHTS, every=0)


def test_joined_probes_keep_every_candidate_in_order() -> None:
    first = Probe(
        cost([[1.0, 2.0]], [[0, 1]]),
        cost([[3.0, 4.0]], [[0, 0]]),
        np.array([False, True]),
        np.array([[1.0, 0.0], [2.0, 0.0]]),
        np.array([[1.5, 0.0], [2.5, 0.0]]),
    )
    second = Probe(
        cost([[5.0]], [[2]]),
        cost([[6.0]], [[1]]),
        np.array([True]),
        np.array([[3.0, 1.0]]),
        np.array([[3.5, 1.0]]),
    )
    predicted, true, collides, predicted_end, true_end = joined(first, second)
    assert predicted_end[:, 0].tolist() == [1.0, 2.0, 3.0]
    assert true_end[:, 0].tolist() == [1.5, 2.5, 3.5]
    assert predicted.total.tolist() == [[1.0, 2.0, 5.0]] and true.total.tolist() == [
        [3.0, 4.0, 6.0]
    ]
    assert predicted.terms["collision_vehicle"].tolist() == [[0.0, 1.0, 2.0]]
    assert collides.tolist() == [False, True, True]


def test_joined_proposals_put_each_sources_candidates_after_the_last() -> None:
    both = joined_proposals(random_proposals(2, 4, seed=0), random_proposals(3, 4, seed=1))
    alone = random_proposals(2, 4, seed=0)({})
    out = both({})
    assert out.shape == (1, 5, 4, 3)
    torch.testing.assert_close(out[:, :2], alone)
    torch.testing.assert_close(out[:, 2:], random_proposals(3, 4, seed=1)({}))


def test_the_stop_candidate_stops_where_every_other_candidate_runs_into_the_car_ahead() -> None:
    torch.manual_seed(0)
    model = WorldModel(preset("smoke")).eval()
    horizon, full_throttle = 6, torch.tensor([0.0, 1.0, 0.0]).expand(1, 3, 6, 3)
    checks = path_checks(planner_settings({}, vehicle_check=True), DEFAULT_SENSOR, 0.5)
    actions = []
    for proposals in (
        lambda obs: full_throttle,
        joined_proposals(lambda obs: full_throttle, stop_proposal(horizon)),
    ):
        env = crash_env(gap=20.0)
        obs = env.unwrapped.observation_type.observe()  # the car ahead in view
        n = proposals(obs).shape[1]
        planner = PlanningAgent(
            model,
            proposals,
            WEIGHTS,
            horizon,
            n,
            checks=checks,
            kinematic_ego=True,
            terminal_events=("collision_vehicle",),
        )
        planner.reset(env.unwrapped)
        actions.append(planner.act(obs, {"time": 0.0}))
        env.close()
    assert actions[0].tolist() == [0.0, 1.0, 0.0]  # nothing else to pick: into the car
    assert actions[1].tolist() == list(STOP_ACTION)  # the one candidate that brakes
    stop = stop_proposal(4)({})
    assert stop.shape == (1, 1, 4, 3) and (stop == torch.tensor(STOP_ACTION)).all()


def test_weight_overrides_parse_known_events_and_refuse_the_rest() -> None:
    items = ["collision_vehicle=90", "off_road=2.5"]
    assert selection.event_weights(items) == {"collision_vehicle": 90.0, "off_road": 2.5}
    with pytest.raises(ValueError, match="unknown event 'nope'"):
        selection.event_weights(["nope=1"])
    with pytest.raises(ValueError, match="with a number"):
        selection.event_weights(["off_road=high"])
    with pytest.raises(SystemExit):  # the command says so before it loads any run
        selection.main(["--run", "nowhere", "--weight", "off_road"])
