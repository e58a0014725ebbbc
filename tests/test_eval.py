"""The benchmark: route scoring, the results store, PDMS rollouts, evaluate end to end."""

from __future__ import annotations

import contextlib
import os
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import PROC, children, crash_env, edit_env_file, kill_when, survivors_of_sigterm
from hydra import compose, initialize_config_dir

from rawmpc_lit.agents.privileged import IDMAgent
from rawmpc_lit.env import SCENARIOS, make_env
from rawmpc_lit.env.raster import RasterSpec
from rawmpc_lit.eval import pdms, runner, table
from rawmpc_lit.eval.figures import to_pixels
from rawmpc_lit.eval.metrics import poisson_rate, wilson
from rawmpc_lit.eval.routes import RouteTrajectory, drive_route, infractions, onsets, route_metrics
from rawmpc_lit.eval.runner import scenario_config
from rawmpc_lit.eval.store import COLUMNS, ResultStore, RouteKey
from rawmpc_lit.eval.store import main as store_main
from rawmpc_lit.evaluate import evaluate
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.paths import CONFIG_DIR, PROJECT_ROOT


def trajectory(events: np.ndarray, progress_end: float, termination: str | None) -> RouteTrajectory:
    """A straight route at 10 m/s, 1 m per frame, 5 frames per step, with the given events."""
    steps = len(events) - 1
    frames = np.zeros((5 * steps + 1, 5), dtype=np.float32)
    frames[:, 0] = np.arange(len(frames))
    frames[:, 3] = 10.0
    frames[:, 4] = 20.0
    progress = np.linspace(0.0, progress_end, steps + 1)
    return RouteTrajectory(
        frames, progress, events, np.zeros((steps, 3)), 100.0, termination, frame_dt=0.1
    )


def test_onsets_count_runs() -> None:
    assert onsets(np.array([0, 1, 1, 0, 1, 0, 0, 1], bool)) == 3
    assert onsets(np.zeros(4, bool)) == 0


def test_route_with_a_vehicle_and_a_static_collision_scores_rc_times_both_penalties() -> None:
    events = np.zeros((11, 4), dtype=bool)
    events[3, 0] = True  # collision_vehicle
    events[6:8, 1] = True  # one static collision spanning two steps
    m = route_metrics(trajectory(events, 50.0, "collision"), 50.0, 20)
    assert m["route_completion"] == pytest.approx(50.0)
    assert m["penalty"] == pytest.approx(0.6 * 0.65)
    assert m["driving_score"] == pytest.approx(50.0 * 0.6 * 0.65)
    assert m["success"] == 0.0 and m["collision"] == 1.0 and m["ended_off_road"] == 0.0
    assert m["efficiency"] == pytest.approx(50.0)  # 10 m/s among 20 m/s traffic
    assert m["progress_m"] == pytest.approx(50.0)  # half of the 100 m route driven


def test_rule_violations_off_route_distance_and_timeouts() -> None:
    events = np.zeros((11, 4), dtype=bool)
    events[1:3, 3] = events[5, 3] = True  # two separate violations
    events[9:11, 2] = True  # off road for 2 of 10 equal steps: 20% of the distance
    counts, off_pct = infractions(trajectory(events, 80.0, None))
    assert counts == {"collision_vehicle": 0, "collision_static": 0, "red_light": 2, "timeout": 1}
    assert off_pct == pytest.approx(20.0)
    m = route_metrics(trajectory(events, 80.0, None), 50.0, 20)
    assert m["penalty"] == pytest.approx(0.7**2 * 0.7 * 0.8)
    assert m["ended_off_road"] == 0.0  # off the road at the end, but the time limit ended it
    clean = route_metrics(trajectory(np.zeros((11, 4), bool), 100.0, "route_completed"), 50, 20)
    assert clean["success"] == 1.0 and clean["driving_score"] == 100.0
    assert clean["ended_off_road"] == 0.0
    left = route_metrics(trajectory(events, 60.0, "off_road"), 50.0, 20)
    assert left["ended_off_road"] == 1.0 and left["infractions/timeout"] == 0.0
    assert left["ended_stuck"] == clean["ended_stuck"] == m["ended_stuck"] == 0.0
    stuck = route_metrics(trajectory(events, 60.0, "stuck"), 50.0, 20)
    assert stuck["ended_stuck"] == 1.0 and stuck["infractions/timeout"] == 1.0
    assert stuck["ended_off_road"] == 0.0


def test_idm_route_is_recorded_frame_by_frame() -> None:
    agent = IDMAgent()
    env = make_env("rawmpc/highway-v0", {"record_frames": True, **agent.env_config})
    route = drive_route(agent, env, seed=10_000)
    steps = len(route.actions)
    assert route.frames.shape == (5 * steps + 1, 5)
    assert np.all(np.diff(route.progress) >= 0)
    m = route_metrics(route, 50.0, 20)
    # The expert completes this route with no infraction: full RC, no penalty, DS = RC.
    assert m["route_completion"] == m["driving_score"] == 100.0 and m["penalty"] == 1.0
    assert m["collision"] == m["ended_off_road"] == m["ended_stuck"] == 0.0
    assert m["progress_m"] == route.route_length and m["steps"] == steps
    assert 0 <= m["comfortness"] <= 100


def test_store_files_a_route_all_or_nothing_and_never_twice(tmp_path) -> None:
    store = ResultStore(tmp_path / "r.sqlite")
    key = RouteKey("run", "idm", "abc", "highway", 10_000)
    store.add(key, {"driving_score": 80.0, "success": 0.0})
    store.add(key, {"driving_score": 80.0, "success": 0.0})  # a resumed run files it again
    assert len(store.frame()) == 2
    with pytest.raises(sqlite3.IntegrityError):
        store.add(RouteKey("run", "idm", "abc", "highway", 10_001), {"ds": 1.0, None: 2.0})
    assert len(store.frame()) == 2  # nothing of the failed route
    assert store.done("run", "abc", "driving_score") == {("highway", 10_000)}
    assert set(store.frame(route_seed=[10_000]).metric) == {"driving_score", "success"}


def test_the_current_frame_holds_each_run_as_it_was_last_evaluated(tmp_path) -> None:
    store = ResultStore(tmp_path / "r.sqlite")
    file = lambda run, config, ds: store.add(  # noqa: E731
        RouteKey(run, "rawmpc", config, "highway", 10_000), {"driving_score": ds}
    )
    file("a/seed0", "old", 10.0)
    file("a/seed0", "new", 20.0)
    file("b/seed0", "new", 30.0)
    file("b/seed0", "old", 40.0)
    current = lambda: store.current_frame().set_index("run_id").value.to_dict()  # noqa: E731
    assert current() == {"a/seed0": 20.0, "b/seed0": 40.0}  # unlogged: the last filed row's
    store.mark_evaluated("a/seed0", "old")  # a rerun of the old command, all of it cached
    store.mark_evaluated("b/seed0", "new")
    assert current() == {"a/seed0": 10.0, "b/seed0": 30.0}
    store.mark_evaluated("a/seed0", "unfiled")  # evaluated since, nothing filed yet
    assert current() == {"b/seed0": 30.0}
    assert len(store.frame()) == 4  # nothing is dropped from the store itself


def test_merged_stores_read_as_one_and_keep_each_runs_last_evaluation(tmp_path) -> None:
    first, second = ResultStore(tmp_path / "a.sqlite"), ResultStore(tmp_path / "b.sqlite")
    for seed, store in ((0, first), (1, second)):
        store.add(RouteKey(f"q/seed{seed}", "rawmpc", "h", "highway", 10_000), {"collision": seed})
        store.mark_evaluated(f"q/seed{seed}", "h")
    first.add(RouteKey("q/seed2", "rawmpc", "old", "highway", 10_000), {"collision": 5.0})
    first.mark_evaluated("q/seed2", "old")
    time.sleep(0.01)
    second.add(RouteKey("q/seed2", "rawmpc", "new", "highway", 10_000), {"collision": 7.0})
    second.mark_evaluated("q/seed2", "new")  # evaluated again since, into the other store
    merged = tmp_path / "merged.sqlite"
    assert store_main(["merge", "--into", str(merged), str(first.path), str(second.path)]) == 0
    store = ResultStore(merged)
    current = store.current_frame().set_index("run_id").value.to_dict()
    assert current == {"q/seed0": 0.0, "q/seed1": 1.0, "q/seed2": 7.0}
    assert len(store.frame()) == 4  # both configurations of seed 2 are kept
    reverse = ResultStore(tmp_path / "reverse.sqlite")  # the older log entry merged last
    reverse.merge(second)
    reverse.merge(first)
    assert reverse.current_frame().set_index("run_id").value["q/seed2"] == 7.0
    assert store.merge(second) == 0  # merging again adds nothing
    second.mark_evaluated("q/seed2", "old")  # a later log entry in the source wins
    store.merge(second)
    assert store.current_frame().set_index("run_id").value["q/seed2"] == 5.0
    with pytest.raises(ValueError, match="into itself"):
        store.merge(ResultStore(merged))
    for stores in ([str(tmp_path / "missing.sqlite")], [str(first.path), str(merged)]):
        with pytest.raises(SystemExit):
            store_main(["merge", "--into", str(merged), *stores])


def test_an_extract_holds_the_current_rows_of_the_runs_named_and_no_others(tmp_path) -> None:
    source = ResultStore(tmp_path / "all.sqlite")
    for run, config, value in (("q/a/seed0", "old", 1.0), ("q/a/seed0", "new", 2.0)):
        for seed in (10_000, 10_001):
            source.add(RouteKey(run, "rawmpc", config, "highway", seed), {"collision": value})
    source.mark_evaluated("q/a/seed0", "new")
    source.add(RouteKey("q/b/seed0", "idm", "h", "highway", 10_000), {"collision": 3.0})
    source.mark_evaluated("q/b/seed0", "h")
    source.add(RouteKey("other/seed0", "idm", "h", "highway", 10_000), {"collision": 4.0})
    into = tmp_path / "extract.sqlite"
    assert (
        store_main(["extract", str(source.path), "--runs", "q/a/", "q/b/", "--into", str(into)])
        == 0
    )
    extract = ResultStore(into)
    assert len(extract.frame()) == 3  # the old configuration and the other run are left out
    wanted = source.current_frame().query("run_id != 'other/seed0'")
    key = list(COLUMNS)
    got = extract.current_frame().sort_values(key).reset_index(drop=True)
    pd.testing.assert_frame_equal(got, wanted.sort_values(key).reset_index(drop=True))
    with contextlib.closing(sqlite3.connect(into)) as db:  # their log entries came along
        logged = set(db.execute("SELECT run_id, config_hash FROM evaluations"))
    assert logged == {("q/a/seed0", "new"), ("q/b/seed0", "h")}
    with pytest.raises(SystemExit):  # no run matches
        store_main(["extract", str(source.path), "--runs", "none/", "--into", str(into)])
    assert len(ResultStore(into).frame()) == 3  # an existing store is kept as it was
    new = tmp_path / "new.sqlite"
    with pytest.raises(SystemExit):
        store_main(["extract", str(source.path), "--runs", "none/", "--into", str(new)])
    assert not new.exists()  # and none is left behind


def test_table_has_a_row_per_config_of_an_agent(tmp_path) -> None:
    store = ResultStore(tmp_path / "r.sqlite")
    for config, scores in (("aaaaaaaaaa11", (80.0, 60.0)), ("bbbbbbbbbb22", (10.0, 30.0))):
        for seed, ds in enumerate(scores):
            store.add(RouteKey("run", "rawmpc", config, "highway", seed), {"driving_score": ds})
    lines = table.markdown(table.summarize(store.frame())).splitlines()
    rows = {line.split("|")[2].strip(): line for line in lines[2:]}
    assert set(rows) == {"aaaaaaaa", "bbbbbbbb"}
    assert "70.0 [" in rows["aaaaaaaa"] and "20.0 [" in rows["bbbbbbbb"]


def test_table_command_filters_scenarios_and_shows_the_collision_share(tmp_path, capsys) -> None:
    store = ResultStore(tmp_path / "r.sqlite")
    for run, hits in (
        ("quality/rawmpc/seed0", (1.0, 0.0, 0.0, 0.0)),
        ("quality/x/seed0", (1, 1, 0, 0)),
    ):
        for seed, hit in enumerate(hits):
            scenario = "highway" if seed < 2 else "construction_zone"
            key = RouteKey(run, "rawmpc", "aaaaaaaaaa11", scenario, seed)
            store.add(key, {"driving_score": 50.0, "collision": float(hit)})
    args = ["--results", str(tmp_path / "r.sqlite"), "--columns", "Collision", "DS"]
    table.main(args)
    rows = {line.split("|")[3].strip(): line for line in capsys.readouterr().out.splitlines()[2:]}
    assert set(rows) == {"quality/rawmpc/seed0", "quality/x/seed0"}
    assert "| 25.0 [" in rows["quality/rawmpc/seed0"] and "| 50.0 [" in rows["quality/x/seed0"]
    table.main([*args, "--scenarios", "highway"])
    rows = {line.split("|")[3].strip(): line for line in capsys.readouterr().out.splitlines()[2:]}
    assert "| 50.0 [" in rows["quality/rawmpc/seed0"] and "| 100.0 [" in rows["quality/x/seed0"]
    # Route seeds 1 and 2 only: rawmpc hit on neither, x on one of the two.
    table.main([*args, "--route-seeds", "1", "3"])
    rows = {line.split("|")[3].strip(): line for line in capsys.readouterr().out.splitlines()[2:]}
    assert "| 0.0 [" in rows["quality/rawmpc/seed0"] and "| 50.0 [" in rows["quality/x/seed0"]
    for empty in (["1", "1"], ["3", "1"]):
        with pytest.raises(SystemExit):
            table.main([*args, "--route-seeds", *empty])
        assert "holds no seed" in capsys.readouterr().err
    with pytest.raises(SystemExit):  # seeds none of the runs has
        table.main([*args, "--route-seeds", "4", "9"])
    assert "no results match" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        table.main([*args, "--scenarios", "nowhere"])
    with pytest.raises(SystemExit):  # the store's directory, not the store
        table.main(["--results", str(tmp_path)])
    assert "no results store at" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("column", "metric"), [("OffRoad", "ended_off_road"), ("Stuck", "ended_stuck")]
)
def test_how_routes_ended_columns_are_shares_of_routes(tmp_path, column, metric) -> None:
    store = ResultStore(tmp_path / "r.sqlite")
    for seed, ended in enumerate((1.0, 0.0, 0.0, 0.0)):
        key = RouteKey("run", "rawmpc", "aaaaaaaaaa11", "highway", seed)
        store.add(key, {"driving_score": 50.0, metric: ended})
    summary = table.summarize(store.frame()).iloc[0]
    assert summary[f"{column}/mean"] == pytest.approx(25.0)
    low, high = wilson(1, 4)
    interval = (summary[f"{column}/low"], summary[f"{column}/high"])
    assert interval == pytest.approx((100 * low, 100 * high))


def test_collision_kinds_are_shares_of_routes_that_add_up_to_the_collisions(tmp_path) -> None:
    store = ResultStore(tmp_path / "r.sqlite")
    kinds = ((1.0, 0.0), (0.0, 1.0), (0.0, 0.0), (0.0, 0.0))  # (static, vehicle) per route
    for seed, (static, vehicle) in enumerate(kinds):
        key = RouteKey("run", "rawmpc", "aaaaaaaaaa11", "highway", seed)
        store.add(
            key,
            {
                "driving_score": 50.0,
                "collision": max(static, vehicle),
                "infractions/collision_static": static,
                "infractions/collision_vehicle": vehicle,
            },
        )
    summary = table.summarize(store.frame()).iloc[0]
    assert summary["StaticCollision/mean"] == summary["VehicleCollision/mean"] == 25.0
    assert summary["Collision/mean"] == 50.0
    low, high = wilson(1, 4)
    interval = (summary["StaticCollision/low"], summary["StaticCollision/high"])
    assert interval == pytest.approx((100 * low, 100 * high))
    assert {"StaticCollision", "VehicleCollision"} <= table.LOWER_IS_BETTER


def test_collisions_per_km_divide_the_collided_routes_by_the_distance_driven(tmp_path) -> None:
    store = ResultStore(tmp_path / "r.sqlite")
    for seed, (hit, metres) in enumerate(((1.0, 200.0), (0.0, 300.0), (0.0, 0.0))):
        key = RouteKey("run", "rawmpc", "aaaaaaaaaa11", "highway", seed)
        store.add(key, {"driving_score": 50.0, "collision": hit, "progress_m": metres})
    summary = table.summarize(store.frame()).iloc[0]
    assert summary["CollisionPerKm/mean"] == pytest.approx(2.0)  # 1 collision in 0.5 km
    _, low, high = poisson_rate(1, 0.5)
    interval = (summary["CollisionPerKm/low"], summary["CollisionPerKm/high"])
    assert interval == pytest.approx((low, high))
    assert "CollisionPerKm" in table.LOWER_IS_BETTER
    older = ResultStore(tmp_path / "old.sqlite")  # routes filed before progress_m existed
    older.add(RouteKey("run", "rawmpc", "aaaaaaaaaa11", "highway", 0), {"collision": 1.0})
    assert "CollisionPerKm/mean" not in table.summarize(older.frame())


def test_replayed_traffic_follows_its_log_whatever_the_ego_does() -> None:
    env = make_env("rawmpc/highway-v0", {"record_frames": True, "expert_in_info": True})
    state = pdms.log_state(env, seed=10_000, start=6, history=5, steps=4)
    assert state is not None and state.actions.shape == (4, 3)
    sim = pdms.replay_copy(state)
    replay = [v for v in sim.road.vehicles if isinstance(v, pdms.ReplayVehicle)]
    assert len(replay) == len(sim.road.vehicles) - 1
    for _ in range(3):
        sim.step(np.array([0.0, 0.0, 1.0], np.float32))  # the ego brakes, unlike the log
    for vehicle in replay:
        np.testing.assert_allclose(vehicle.position, vehicle.states[14, :2])  # 3 steps x 5 frames


@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_every_scenario_replays_a_logged_state(scenario) -> None:
    env = make_env(scenario, {"record_frames": True, "expert_in_info": True})
    state = next(s for seed in range(10_000, 10_010) if (s := pdms.log_state(env, seed, 6, 5, 4)))
    run = pdms.rollout(IDMAgent(), state, steps=4)
    scores = pdms.pdms_scores(run, run.progress)
    # The driver that logged the state drives it again: no collision, off-road step or TTC hit.
    assert scores["nc"] == scores["dac"] == scores["ttc"] == 1.0
    assert scores["pdms"] == pytest.approx((10 + 2 * scores["c"]) / 12)


def test_ttc_sees_a_car_just_ahead_and_nothing_on_an_empty_road() -> None:
    near = crash_env(gap=7.0, lead_speed=5.0).unwrapped
    assert pdms.ttc_hit(near)
    empty = make_env("rawmpc/highway-v0", {"vehicles_count": 0})
    empty.reset(seed=0)
    assert not pdms.ttc_hit(empty.unwrapped)
    assert pdms.corners_on_road(empty.unwrapped).all()


def test_pdms_progress_is_against_the_reference_progress() -> None:
    env = make_env("rawmpc/highway-v0", {"record_frames": True, "expert_in_info": True})
    state = pdms.log_state(env, seed=10_001, start=6, history=5, steps=4)
    run = pdms.rollout(IDMAgent(), state, steps=4)
    assert run.progress > 5.0  # 2 s of highway driving, beyond EP's 5 m floor
    ahead = pdms.pdms_scores(run, 2 * run.progress)  # a reference that went twice as far
    assert ahead["ep"] == pytest.approx(0.5)
    assert ahead["pdms"] == pytest.approx(
        ahead["nc"] * ahead["dac"] * (2.5 + 5 * ahead["ttc"] + 2 * ahead["c"]) / 12
    )
    assert pdms.pdms_scores(run, 0.5 * run.progress)["ep"] == 1.0  # one that went less far


def test_ego_frame_points_land_on_the_right_pixels() -> None:
    spec = RasterSpec(rows=64, cols=64, resolution=1.0, ahead=40.0)
    np.testing.assert_allclose(to_pixels(np.array([0.0, 0.0]), spec), [39.5, 31.5])
    np.testing.assert_allclose(to_pixels(np.array([10.0, -2.0]), spec), [29.5, 29.5])


def eval_cfg(tmp_path: Path, *overrides: str):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(
            config_name="evaluate",
            overrides=[
                "scale=smoke",
                f"results={tmp_path / 'results.sqlite'}",
                f"eval.out_dir={tmp_path / 'out'}",
                f"run_dir={tmp_path / 'run'}",
                "eval.workers=1",
                "train.workers=1",
                *overrides,
            ],
        )


def test_a_task_files_its_metrics_under_the_key_and_its_pdms_reference_under_the_oracles(
    tmp_path,
) -> None:
    overrides = ("agent=idm", "eval.scenarios=[highway]", "eval.routes=0", "eval.pdms.routes=2")
    cfg = eval_cfg(tmp_path, *overrides)
    store = ResultStore(cfg.results)
    task = runner.Task("pdms", "highway", 10_000, None)
    runner.file_result(cfg, store, task, {"pdms": 0.5}, {"reference_progress_m": 42.0}, "k1")
    filed = store.frame().set_index("run_id")
    assert filed.loc[cfg.run_id, ["config_hash", "metric", "value"]].tolist() == ["k1", "pdms", 0.5]
    reference = filed.loc[runner.REFERENCE_RUN]
    assert reference.config_hash == runner.reference_hash(cfg, "highway")
    assert (reference.metric, reference.value) == ("reference_progress_m", 42.0)
    # Under its key the task is done; under another it is not, and the reference is reused.
    assert runner.tasks(cfg, store, False, "k1") == [runner.Task("pdms", "highway", 10_001, None)]
    assert runner.tasks(cfg, store, False, "k2") == [
        runner.Task("pdms", "highway", 10_000, 42.0),
        runner.Task("pdms", "highway", 10_001, None),
    ]


def test_the_pdms_reference_depends_on_the_oracles_planner_settings_only(tmp_path) -> None:
    base = runner.reference_hash(eval_cfg(tmp_path, "agent=idm"), "highway")
    agent_only = (
        "planner.map_check=true",
        "planner.check_clearance=0.5",
        "planner.kinematic_ego=true",
    )
    for override in agent_only:  # what the evaluated agent's planning reads, not the oracle
        assert runner.reference_hash(eval_cfg(tmp_path, "agent=idm", override), "highway") == base
    for override in ("planner.horizon=5", "planner.num_candidates=4", "planner=highway_scale"):
        assert runner.reference_hash(eval_cfg(tmp_path, "agent=idm", override), "highway") != base


def test_an_edit_of_a_scenario_file_it_reads_changes_the_results_key(tmp_path, monkeypatch) -> None:
    # Trained on the merge, evaluated on the highway: the config holds the highway's name only.
    evaluated = ("agent=idm", "env=merge", "eval.scenarios=[highway]")
    mixed = (*evaluated, "train.extra_scenarios=[construction_zone]")
    before = [runner.config_hash(eval_cfg(tmp_path, *o)) for o in (evaluated, mixed)]
    edit_env_file(tmp_path, monkeypatch, "highway", vehicles_count=3)
    edited = [runner.config_hash(eval_cfg(tmp_path, *o)) for o in (evaluated, mixed)]
    assert edited[0] != before[0] and edited[1] != before[1]
    edit_env_file(tmp_path, monkeypatch, "construction_zone", zone_length=20.0)
    assert runner.config_hash(eval_cfg(tmp_path, *evaluated)) == edited[0]  # it reads no zone
    assert runner.config_hash(eval_cfg(tmp_path, *mixed)) != edited[1]  # trained with the zone


def test_an_agent_without_training_refuses_a_seed_that_is_not_an_integer(tmp_path) -> None:
    with pytest.raises(ValueError, match="seed must be an integer, got 'abc'"):
        evaluate(eval_cfg(tmp_path, "agent=idm", "seed=abc"))
    assert not (tmp_path / "results.sqlite").exists()


@pytest.mark.slow
def test_evaluate_idm_writes_a_summary_with_every_metric(tmp_path) -> None:
    summary = evaluate(eval_cfg(tmp_path, "agent=idm", "eval.scenarios=[highway,merge]"))
    row = summary.iloc[0]
    assert row["DS/n"] == 2
    filed = route_means(tmp_path, "driving_score", "success", "comfortness")
    assert row["DS/mean"] == pytest.approx(filed["driving_score"])  # the summary is its routes'
    assert row["SR/mean"] == pytest.approx(100 * filed["success"])
    assert row["Comfortness/mean"] == pytest.approx(filed["comfortness"])
    assert row["PDMS/n"] >= 1
    assert (tmp_path / "out" / "summary.md").read_text().startswith("| agent")
    assert len(list((tmp_path / "out" / "trajectories").glob("*.npz"))) == 2


def route_means(tmp_path: Path, *metrics: str) -> dict[str, float]:
    """The mean over the routes filed in ``eval_cfg``'s store of each of ``metrics``."""
    rows = ResultStore(tmp_path / "results.sqlite").frame(metric=metrics)
    assert set(rows.metric) == set(metrics)
    return rows.groupby("metric").value.mean().to_dict()


def evaluate_command(*overrides: str) -> tuple[list[str], dict[str, str]]:
    """``python -m rawmpc_lit.evaluate <overrides>`` and an environment that imports this
    checkout, for a test that runs the evaluation as its own process."""
    command = [sys.executable, "-m", "rawmpc_lit.evaluate", *overrides]
    return command, {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}


@pytest.mark.slow
def test_an_evaluation_stopped_early_drops_its_queued_routes(tmp_path) -> None:
    only_routes = ("eval.scenarios=[highway]", "eval.routes=40", "eval.pdms.routes=0")
    cfg = eval_cfg(tmp_path, "agent=idm", *only_routes)
    todo = runner.tasks(cfg, ResultStore(cfg.results), False, "key")
    assert len(todo) == 40
    results = runner.execute(cfg, None, todo, workers=2)
    next(results)
    results.close()  # as Ctrl-C does in the loop over them: the routes running end unfinished
    driven = list((tmp_path / "out" / "trajectories").glob("*.npz"))
    # The first route and any that ended as it was yielded; the routes the two workers held
    # save nothing, and driving every queued route would leave 40.
    assert 1 <= len(driven) <= 3, len(driven)


@pytest.mark.slow
@pytest.mark.skipif(not PROC.exists(), reason="reads processes from /proc")
def test_a_terminated_evaluation_stops_its_workers(tmp_path) -> None:
    args = ["agent=idm", "scale=smoke", "eval.scenarios=[highway]", "eval.routes=40"]
    command, env = evaluate_command(
        *args,
        "eval.pdms.routes=0",
        "eval.workers=2",
        f"results={tmp_path / 'r.sqlite'}",
        f"eval.out_dir={tmp_path / 'out'}",
    )
    process = subprocess.Popen(command, cwd=tmp_path, env=env, start_new_session=True)

    def route_workers() -> set[int]:
        return {
            pid
            for pid in children(process.pid)
            if b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
        }

    returncode, survivors = survivors_of_sigterm(process, route_workers, least=2)
    assert returncode != 0  # interrupted, not finished
    assert not survivors, "route workers outlived the evaluation"
    assert len(ResultStore(tmp_path / "r.sqlite").frame(metric="driving_score")) < 40


@pytest.mark.slow
def test_killed_evaluation_resumes_without_losing_or_duplicating_a_route(tmp_path) -> None:
    args = ["agent=idm", "eval.routes=4", "eval.pdms.routes=0", "scale=smoke"]
    common = [
        f"results={tmp_path / 'killed.sqlite'}",
        f"eval.out_dir={tmp_path / 'out'}",
        "eval.workers=1",
    ]
    command, env = evaluate_command(*args, *common)
    process = subprocess.Popen(command, cwd=tmp_path, env=env, start_new_session=True)
    kill_when(  # once a first route is filed
        process,
        lambda: len(ResultStore(tmp_path / "killed.sqlite").frame(metric="driving_score")) >= 1,
        timeout=120,
    )
    filed_before = len(ResultStore(tmp_path / "killed.sqlite").frame())
    subprocess.run(command, cwd=tmp_path, env=env, check=True)
    resumed = ResultStore(tmp_path / "killed.sqlite").frame()
    assert filed_before < len(resumed)
    assert not resumed.duplicated(["scenario", "route_seed", "metric"]).any()
    assert resumed.route_seed.nunique() == 4
    fresh = evaluate(eval_cfg(tmp_path / "fresh", *args))  # the same routes, never killed
    uninterrupted = ResultStore(tmp_path / "fresh" / "results.sqlite").frame()
    merged = resumed.merge(uninterrupted, on=["scenario", "route_seed", "metric"])
    assert len(merged) == len(uninterrupted) == len(resumed)
    np.testing.assert_allclose(merged.value_x, merged.value_y)
    assert fresh.iloc[0]["DS/n"] == 4


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["oracle", "rawmpc"])
def test_planning_agents_are_evaluated_and_explained(tmp_path, agent) -> None:
    from rawmpc_lit.explain import explain

    small = ["planner.num_candidates=4"] if agent == "oracle" else []  # N x H simulator copies
    summary = evaluate(eval_cfg(tmp_path, f"agent={agent}", *small))
    assert summary.iloc[0]["DS/n"] == 1
    if agent == "rawmpc":  # has a world model: event quality on held-out risky episodes
        assert "events/episodes" in summary.columns
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            config_name="explain",
            overrides=[
                "scale=smoke",
                f"agent={agent}",
                f"run_dir={tmp_path / 'run'}",
                f"explain.out_dir={tmp_path / 'fig'}",
                "explain.step=2",
                "explain.max_steps=4",
                *small,
            ],
        )
    figure, gif = explain(cfg)
    assert figure.stat().st_size > 10_000 and gif.exists()


def test_explain_refuses_a_misspelt_scenario_before_training(tmp_path) -> None:
    from rawmpc_lit.explain import explain

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            config_name="explain",
            overrides=["scale=smoke", f"run_dir={tmp_path / 'run'}", "explain.scenario=hihgway"],
        )
    with pytest.raises(ValueError, match="unknown scenario 'hihgway'"):
        explain(cfg)
    assert not (tmp_path / "run").exists()  # nothing was trained for it


@pytest.mark.parametrize("agent", ["bc", "ppo", "mbrl", "idm"])
def test_explain_refuses_an_agent_that_does_not_plan_before_training(tmp_path, agent) -> None:
    from rawmpc_lit.explain import explain

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            config_name="explain",
            overrides=["scale=smoke", f"agent={agent}", f"run_dir={tmp_path / 'run'}"],
        )
    with pytest.raises(ValueError, match=f"agent '{agent}' does not plan"):
        explain(cfg)
    assert not (tmp_path / "run").exists()  # nothing was trained for it


def test_every_scenario_is_seen_through_the_configured_sensor(tmp_path) -> None:
    for velocity, channels in (("true", 7), ("false", 5)):
        cfg = eval_cfg(tmp_path, f"env.config.observation.velocity_channels={velocity}")
        for scenario in ("highway", "construction_zone"):
            observation = scenario_config(cfg, scenario)["config"]["observation"]
            assert RasterSpec.from_config(observation).shape == (channels, 64, 64)


@pytest.mark.slow
def test_a_run_without_velocity_channels_trains_and_is_evaluated_without_them(tmp_path) -> None:
    summary = evaluate(
        eval_cfg(tmp_path, "agent=rawmpc", "env.config.observation.velocity_channels=false")
    )
    assert summary.iloc[0]["DS/n"] == 1 and "events/episodes" in summary.columns
    run_dir = tmp_path / "run"
    model = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt").model
    assert model.cfg.bev_channels == 5
    assert ReplayBuffer.load(run_dir / "buffer.npz").bev.shape[1:] == (5, 64, 64)
    elsewhere = eval_cfg(tmp_path / "other", "agent=rawmpc", f"checkpoint={run_dir}")
    with pytest.raises(ValueError, match="velocity_channels=false"):  # the default has them
        evaluate(elsewhere)


@pytest.mark.slow
@pytest.mark.parametrize("agent", ["bc", "ppo", "mbrl", "rawmpc_nowarmup"])
def test_every_learning_baseline_trains_at_smoke_scale_and_is_evaluated(tmp_path, agent) -> None:
    summary = evaluate(eval_cfg(tmp_path, f"agent={agent}"))
    row = summary.iloc[0]
    assert row["agent"] == agent and row["DS/n"] == 1
    filed = route_means(tmp_path, "driving_score", "route_completion")
    assert row["DS/mean"] == pytest.approx(filed["driving_score"])  # its one route's
    assert row["RC/mean"] == pytest.approx(filed["route_completion"])
    assert (tmp_path / "run" / "summary.json").exists()


def _long_run(values: list[float]) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "scenario": "highway",
            "route_seed": range(len(values)),
            "metric": "collision",
            "value": values,
        }
    )


def test_pivots_kept_pivots_each_run_once_and_only_inside_the_block() -> None:
    a, b = _long_run([0.0, 1.0]), _long_run([1.0, 1.0])
    with table.pivots_kept():
        first = table.by_item(a)
        assert table.by_item(a) is first  # the kept table
        assert table.by_item(b) is not first
        pd.testing.assert_frame_equal(
            table.by_item(b),
            b.pivot_table(index=["scenario", "route_seed"], columns="metric", values="value"),
        )
        with table.pivots_kept():  # a nested block keeps the outer one's tables
            assert table.by_item(a) is first
    fresh = table.by_item(a)
    assert fresh is not first and table.by_item(a) is not fresh  # outside: pivoted every call
    pd.testing.assert_frame_equal(fresh, first)
