"""Ablation configs and specs, the sweep end to end (and resumed), reports, Optuna, W&B."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import optuna
import pandas as pd
import pytest
import yaml
from helpers import PROC, children, fake_metric_runs, kill_when, survivors_of_sigterm
from hydra import compose, initialize_config_dir
from scipy import stats

from rawmpc_lit import report
from rawmpc_lit.eval.metrics import poisson_rate
from rawmpc_lit.eval.runner import config_hash
from rawmpc_lit.eval.store import ResultStore, RouteKey
from rawmpc_lit.paths import CONFIG_DIR, PROJECT_ROOT
from rawmpc_lit.search import trial_overrides
from rawmpc_lit.sweep import compose_sweep, row_overrides

ABLATIONS = sorted(p.stem for p in (CONFIG_DIR / "ablation").glob("*.yaml"))
PAPER_TABLES = {"main", "pdms", "shift", "framework", "sampling", "supervision", "horizon"}


def sweep_cfg(*overrides: str):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(config_name="sweep", overrides=list(overrides))


def test_there_is_an_ablation_per_paper_table() -> None:
    assert PAPER_TABLES | {"warmup", "control", "events"} <= set(ABLATIONS)


@pytest.mark.parametrize("name", ABLATIONS)
def test_every_row_of_every_ablation_composes(name) -> None:
    cfg = sweep_cfg(f"ablation={name}")
    a = cfg.ablation
    raw = yaml.safe_load((CONFIG_DIR / "ablation" / f"{name}.yaml").read_text())
    assert raw["hydra"]["sweeper"]["params"]["ablation.row"].split(",") == list(a.rows)
    assert a.default in a.rows
    assert set(a.metrics) <= {*report.COLUMNS, *report.RATES, *report.EVENT_COLUMNS}
    for row in a.rows:
        row_cfg = sweep_cfg(f"ablation={name}", f"ablation.row={row}", *row_overrides(cfg, row))
        assert row_cfg.run_id == f"{name}/{row}/seed0"


def test_the_command_line_changes_an_ablations_own_overrides_but_not_its_rows() -> None:
    cfg = sweep_cfg("ablation=events")  # its own: eval.routes=0, eval.events.episodes=6
    command = ["ablation=events", "ablation.row=plain_bce", "eval.events.episodes=30"]
    job = sweep_cfg(*row_overrides(cfg, "plain_bce", [*command, "train.event_balance=true"]))
    assert job.eval.events.episodes == 30 and job.eval.routes == 0
    assert job.train.event_balance is False  # the row's override defines the row
    assert sweep_cfg(*row_overrides(cfg, "full", command)).eval.events.episodes == 30
    with pytest.raises(ValueError, match="no row 'nope'"):
        row_overrides(cfg, "nope", command)


def test_results_are_filed_by_what_a_row_runs_not_by_how_its_table_reads() -> None:
    def row_hash(row: str, *command: str) -> str:
        overrides = ["ablation=quality", *command]
        return config_hash(sweep_cfg(*row_overrides(sweep_cfg(*overrides), row, overrides)))

    plain = row_hash("rawmpc")
    assert row_hash("rawmpc", "ablation.metrics=[Collision]", "report.out_dir=/tmp/x") == plain
    assert row_hash("rawmpc", "threads=2") == plain
    assert row_hash("proposer_alone") != plain  # planner.action_selection=false
    assert row_hash("rawmpc", "planner.horizon=5") != plain


def test_results_are_filed_anew_when_the_code_behind_them_changes(monkeypatch) -> None:
    from rawmpc_lit.eval import runner

    cfg = sweep_cfg("ablation=quality")
    base = config_hash(cfg)
    fingerprinted: list[tuple[str, ...]] = []
    monkeypatch.setattr(
        runner, "code_fingerprint", lambda modules: fingerprinted.append(modules) or "edited"
    )
    assert config_hash(cfg) != base
    assert {"rawmpc_lit.eval.runner", cfg.agent.build, *cfg.agent.stages} == set(fingerprinted[0])


@pytest.mark.parametrize("name", ABLATIONS)
def test_every_spec_names_real_rows_and_metrics(name) -> None:
    a = sweep_cfg(f"ablation={name}").ablation
    spec = yaml.safe_load((PROJECT_ROOT / "ablations" / f"{name}.yaml").read_text())
    assert spec["table"] == a.table and spec["claims"]
    for row, values in spec["paper"].items():
        assert row in a.rows and set(values) <= set(a.metrics), row
    for claim in spec["claims"]:
        assert claim["metric"] in a.metrics
        assert claim["better"] in a.rows and set(claim["than"]) <= set(a.rows)


def test_verdicts_follow_the_intervals() -> None:
    assert report.verdict([(1.0, 0.2, 1.8), (0.5, 0.1, 0.9)]) == "reproduced"
    assert report.verdict([(1.0, 0.2, 1.8), (-0.5, -0.9, -0.1)]) == "contradicted"
    assert report.verdict([(1.0, -0.2, 2.2)]) == "inconclusive"
    # Collision rate: the better row must be lower.
    assert report.verdict([(-1.0, -1.8, -0.2)], lower_is_better=True) == "reproduced"
    assert report.verdict([(1.0, 0.2, 1.8)], lower_is_better=True) == "contradicted"


def fake_runs(values: dict[str, list[list[float]]]) -> dict[str, dict[int, pd.DataFrame]]:
    """Row -> seed -> a run whose routes have the given driving scores."""
    return fake_metric_runs(values, "driving_score")


def runs_of_metrics(metrics: list[str], scores: list[list[float]]) -> dict:
    """One row, ``rawmpc``, whose seeds' routes have ``scores`` in each of ``metrics``."""
    parts = [fake_metric_runs({"rawmpc": scores}, metric)["rawmpc"] for metric in metrics]
    return {"rawmpc": {seed: pd.concat([p[seed] for p in parts]) for seed in parts[0]}}


def test_a_figure_of_many_metrics_wraps_its_panels_onto_rows(tmp_path) -> None:
    eight = ["DS", "SR", "Efficiency", "Comfortness", "RC", "Collision", "OffRoad", "Stuck"]
    runs = runs_of_metrics([report.COLUMNS[c][0] for c in eight], [[0, 1], [1, 1], [0, 0]])

    def size(metrics: list[str]) -> tuple[int, int]:
        cfg = sweep_cfg("ablation=quality", f"ablation.metrics=[{','.join(metrics)}]")
        table = report.build_table(cfg.ablation, runs)
        height, width, _ = plt.imread(report.plot(table, cfg.ablation, tmp_path / "q.png")).shape
        return width, height

    assert report.PANELS_PER_ROW == 4
    (width_4, height_4), (width_8, height_8) = size(eight[:4]), size(eight)
    assert width_8 == width_4  # four panels side by side in both
    assert height_8 > 1.5 * height_4  # a second row of panels below the first


def test_metrics_no_row_has_get_neither_a_panel_nor_a_column(tmp_path) -> None:
    runs = runs_of_metrics(["collision", "route_completion"], [[0, 1], [1, 1], [0, 0]])
    with_events = "Collision,RC,any_collision/recall,any_collision/auroc"
    cfg = sweep_cfg("ablation=quality", f"ablation.metrics=[{with_events}]")
    table = report.build_table(cfg.ablation, runs)
    assert report.shown_metrics(table, cfg.ablation) == ["Collision", "RC"]
    columns = report.wide_strings(table, cfg.ablation, latex=False).columns
    assert sorted(set(columns.get_level_values(0))) == ["Collision", "RC"]
    shown = plt.imread(report.plot(table, cfg.ablation, tmp_path / "shown.png")).shape
    two = sweep_cfg("ablation=quality", "ablation.metrics=[Collision,RC]").ablation
    alone = plt.imread(report.plot(report.build_table(two, runs), two, tmp_path / "two.png"))
    assert shown == alone.shape  # two panels, as if only the two metrics had been asked for
    # A paper value alone keeps its metric: the paper's side of a row not run is still shown.
    table.loc[table.metric == "any_collision/auroc", "paper"] = 0.9
    assert report.shown_metrics(table, cfg.ablation) == ["Collision", "RC", "any_collision/auroc"]


def test_a_report_says_what_made_it_and_on_which_routes() -> None:
    cfg = sweep_cfg("ablation=quality")
    runs = fake_metric_runs({"rawmpc": [[50, 60, 70], [40, 50]]}, "driving_score")
    runs["rawmpc"][1]["route_seed"] += 10_000  # route seeds 10000 and 10001
    other = fake_metric_runs({"rawmpc": [[1]]}, "kept")["rawmpc"][0]  # an event episode
    runs["proposer_alone"] = {0: other.assign(scenario="merge")}
    routes = report.driven_routes(runs)
    assert routes == "Routes: highway 2–3 a training seed (route seeds 0–10001)."
    command = report.command_line("rawmpc_lit.report", ["ablation=quality", "a=[x, y]"])
    assert command == "python -m rawmpc_lit.report ablation=quality 'a=[x, y]'"
    table = report.build_table(cfg.ablation, runs)
    text = report.markdown(table, [], cfg.ablation, routes, command)
    assert f"Made with `{command}`." in text and routes in text
    assert report.driven_routes({}) == "" and "Routes:" not in report.markdown(
        table, [], cfg.ablation
    )


def test_cells_average_over_seeds_and_pair_differences_by_seed() -> None:
    runs = fake_runs({"a": [[80, 90], [60, 70], [70, 80]], "b": [[70, 80], [50, 60], [60, 70]]})
    c = report.cell(runs["a"], "DS")
    low, high = stats.t.interval(0.95, 2, loc=75, scale=stats.sem([85, 65, 75]))
    assert (
        (c.mean, c.n) == (75, 3) and c.low == pytest.approx(low) and c.high == pytest.approx(high)
    )
    mean, low, high = report.difference(runs["a"], runs["b"], "DS")
    assert mean == pytest.approx(10) and low == high == pytest.approx(10)  # the same gain each seed
    single = report.cell(fake_runs({"a": [[80, 90, 100]]})["a"], "DS")
    assert single.n == 3 and single.low < 90 < single.high  # one seed: over its routes


def test_route_share_is_the_routes_sampling_variance_over_the_seeds_spread() -> None:
    # Seed 0: paired differences [1, 0, 1, 0] (mean 0.5, var 1/3, over 4 routes 1/12); seed 1:
    # none (0). The seeds' differences 0.5 and 0 vary by 0.125; the routes' sampling variance,
    # (1/12 + 0) / 2 = 1/24 on average, explains 1/3 of it.
    runs = fake_metric_runs(
        {"a": [[1, 0, 1, 0], [1, 1, 0, 0]], "b": [[0, 0, 0, 0], [1, 1, 0, 0]]}, "collision"
    )
    assert report.route_share(runs["a"], runs["b"], "Collision") == pytest.approx(1 / 3)
    assert np.isnan(report.route_share(runs["a"], runs["b"], "CollisionPerKm"))  # no km stored
    assert np.isnan(report.route_share({0: runs["a"][0]}, {0: runs["b"][0]}, "Collision"))


def test_the_floored_interval_is_never_narrower_than_the_routes_sampling() -> None:
    # Four seeds, each a collision on 1 of 4 routes against 2 of 4: every seed's difference is
    # -25 points, so the seeds' t-interval has no width. The paired route differences [0, -1, 0,
    # 0] vary by 1/4 (2500 points^2), over 4 routes 625: the floor's standard error is
    # sqrt(625 / 4) = 12.5 points.
    runs = fake_metric_runs({"a": [[1, 0, 0, 0]] * 4, "b": [[1, 1, 0, 0]] * 4}, "collision")
    assert report.difference(runs["a"], runs["b"], "Collision") == (-25.0, -25.0, -25.0)
    mean, low, high = report.floored_difference(runs["a"], runs["b"], "Collision")
    half = stats.t.ppf(0.975, 3) * 12.5
    assert mean == -25.0 and (low, high) == (pytest.approx(-25 - half), pytest.approx(-25 + half))
    # Seeds that spread more than their routes keep the seeds' interval.
    spread = fake_metric_runs(
        {"a": [[1, 1, 1, 1], [0, 0, 0, 0], [1, 1, 1, 1]], "b": [[0, 0, 0, 0]] * 3}, "collision"
    )
    plain = report.difference(spread["a"], spread["b"], "Collision")
    assert report.floored_difference(spread["a"], spread["b"], "Collision") == pytest.approx(plain)
    assert plain[1] < plain[0] < plain[2]  # the routes within each seed agree: no floor


def rate_runs(
    collisions: dict[str, list[list[float]]], km: list[float]
) -> dict[str, dict[int, pd.DataFrame]]:
    """Row -> seed -> a run whose routes have the given collisions over ``km`` each."""
    counts = fake_metric_runs(collisions, "collision")
    metres = fake_metric_runs(
        {r: [[k * 1000 for k in km]] * len(s) for r, s in collisions.items()}, "progress_m"
    )
    return {
        row: {seed: pd.concat([run, metres[row][seed]]) for seed, run in seeds.items()}
        for row, seeds in counts.items()
    }


def test_a_rate_per_km_is_floored_at_its_routes_poisson_like_sampling() -> None:
    # Four seeds, each one collision in 4 routes of 0.5 km against none: 0.5 per km on every
    # seed, a zero-width seeds' interval. The rate R = 1 / 2 km; the routes' linearised
    # residuals (c - R k) / mean(k) are [1.5, -0.5, -0.5, -0.5] per km, of variance 1, so over
    # 4 routes a seed's rate has variance 0.25 (a Poisson count of 1 over 2 km: 0.5^2).
    runs = rate_runs({"a": [[1, 0, 0, 0]] * 4, "b": [[0, 0, 0, 0]] * 4}, [0.5] * 4)
    assert report.difference(runs["a"], runs["b"], "CollisionPerKm") == (0.5, 0.5, 0.5)
    variance = report.route_sampling_variance(runs["a"], runs["b"], "CollisionPerKm")
    assert variance == pytest.approx(0.25)
    mean, low, high = report.floored_difference(runs["a"], runs["b"], "CollisionPerKm")
    half = stats.t.ppf(0.975, 3) * math.sqrt(0.25 / 4)
    assert mean == 0.5 and (low, high) == (pytest.approx(0.5 - half), pytest.approx(0.5 + half))


def test_a_rates_sampling_variance_averages_to_its_exact_variance() -> None:
    # 100 seeds x 80 routes of fixed lengths, 0.1 to 1 km, each colliding with probability 0.06
    # on both rows: a seed's rate sum(c) / K has the exact variance n p (1 - p) / K^2 per row.
    # Over eight draws of this data the estimate's ratio to it had mean 0.99 and spread 0.04,
    # so 0.15 is more than three spreads.
    rng = np.random.default_rng(1)
    km = rng.uniform(0.1, 1.0, 80)
    hits = {r: [(rng.random(80) < 0.06).astype(float).tolist() for _ in range(100)] for r in "ab"}
    runs = rate_runs(hits, km.tolist())
    exact = 2 * 80 * 0.06 * 0.94 / km.sum() ** 2
    estimate = report.route_sampling_variance(runs["a"], runs["b"], "CollisionPerKm")
    assert estimate == pytest.approx(exact, rel=0.15)


@pytest.mark.parametrize("seed_effect", [0.0, 0.3], ids=["routes_only", "seeds_differ"])
def test_route_share_tells_route_noise_from_training_noise(seed_effect: float) -> None:
    # 200 seeds x 100 routes of 0/1 outcomes, collision probability p_s on seed s against 0.25:
    # the routes' sampling variance of a seed's difference is p_s (1 - p_s) / 100 + 0.25 * 0.75
    # / 100, the trainings add var(p_s). Without a seed effect the routes explain all of it.
    rng = np.random.default_rng(0)
    p = np.clip(0.25 + rng.normal(0.0, seed_effect, 200), 0.0, 1.0)
    a = [(rng.random(100) < q).astype(float).tolist() for q in p]
    b = [(rng.random(100) < 0.25).astype(float).tolist() for _ in p]
    runs = fake_metric_runs({"a": a, "b": b}, "collision")
    sampling = np.mean(p * (1 - p) / 100 + 0.25 * 0.75 / 100)
    expected = sampling / (sampling + np.var(p))
    assert (expected == 1.0) if seed_effect == 0 else (expected < 0.1)
    share = report.route_share(runs["a"], runs["b"], "Collision")
    assert share == pytest.approx(expected, rel=0.25)


def test_seeds_that_all_score_no_collision_get_the_interval_of_all_their_routes() -> None:
    from rawmpc_lit.eval.metrics import poisson_rate, wilson

    none = fake_metric_runs({"a": [[0] * 40, [0] * 41, [0] * 39]}, "collision")["a"]
    c = report.cell(none, "Collision")
    assert (c.mean, c.low, c.n) == (0.0, 0.0, 3)
    assert c.high == pytest.approx(100 * wilson(0, 120)[1])  # 3.1 %, not the seeds' [0, 0]
    one = report.cell({0: none[0]}, "Collision")  # one seed: over its 40 routes
    assert (one.low, one.n) == (0.0, 40) and one.high == pytest.approx(100 * wilson(0, 40)[1])
    metres = fake_metric_runs({"a": [[250.0] * n for n in (40, 41, 39)]}, "progress_m")["a"]
    driven = {seed: pd.concat([none[seed], metres[seed]]) for seed in none}
    per_km = report.cell(driven, "CollisionPerKm")
    assert (per_km.mean, per_km.low) == (0.0, 0.0)
    assert per_km.high == pytest.approx(1000 * poisson_rate(0, 30_000.0)[2])  # 30 km driven
    # Seeds that differ keep the interval over the seeds; so do equal seeds of a score (below).
    some = report.cell(
        fake_metric_runs({"a": [[0, 1], [0, 0], [1, 0]]}, "collision")["a"], "Collision"
    )
    low, high = stats.t.interval(0.95, 2, loc=100 / 3, scale=stats.sem([50, 0, 50]))
    assert (some.low, some.high) == pytest.approx((0.0, min(high, 100.0))) and low < 0


def test_seeds_that_reproduce_one_run_count_as_one_seed() -> None:
    same = report.cell(fake_runs({"idm": [[80, 90, 100]] * 3})["idm"], "DS")
    one = report.cell(fake_runs({"idm": [[80, 90, 100]]})["idm"], "DS")
    assert (same.mean, same.low, same.high, same.n) == (one.mean, one.low, one.high, 3)
    assert same.low < 90 < same.high  # over the routes, not the zero-width spread of the seeds
    # Seeds with equal means but different routes are seeds: the interval stays over them.
    swapped = report.cell(fake_runs({"a": [[80, 100], [100, 80]]})["a"], "DS")
    assert swapped.low == swapped.high == 90
    # A paired difference still pairs the replicates with the other row's seeds.
    runs = fake_runs({"idm": [[80, 90]] * 3, "b": [[70, 80], [50, 60], [60, 70]]})
    mean, low, high = report.difference(runs["idm"], runs["b"], "DS")
    assert mean == pytest.approx(20) and low < 20 < high


def test_a_report_shows_each_run_as_its_last_command_evaluated_it(tmp_path) -> None:
    store = ResultStore(tmp_path / "r.sqlite")
    for config, ds in (("lambda30", 50.0), ("lambda90", 20.0)):  # one sweep dir, two commands
        for seed in (10_000, 10_001):
            key = RouteKey("quality/rawmpc/seed0", "rawmpc", config, "highway", seed)
            store.add(key, {"driving_score": ds})
    store.mark_evaluated("quality/rawmpc/seed0", "lambda30")
    run = report.load_runs(store, "quality")["rawmpc"][0]
    assert set(run.config_hash) == {"lambda30"} and list(run.value) == [50.0, 50.0]


def test_collision_rate_is_better_lower_in_bold_and_in_verdicts() -> None:
    cfg = sweep_cfg("ablation=quality")
    runs = fake_metric_runs(
        {
            "rawmpc": [[0, 0, 1], [0, 0, 0], [0, 1, 0]],  # 1 of 3 routes, then 0, then 1 of 3
            "random_candidates": [[1, 1, 1], [1, 1, 1], [1, 1, 1]],
            "proposer_alone": [[0, 1, 1], [0, 0, 0], [1, 1, 0]],
        },
        "collision",
    )
    table = report.build_table(cfg.ablation, runs)
    body = report.wide_strings(table, cfg.ablation, latex=False)
    assert body.loc["RaWMPC (proposals + selection)", ("Collision", "ours")].startswith("**22.2")
    # Event scores only exist for the world-model row: a lone value is not "the best".
    only = {
        "rawmpc": {
            seed: pd.DataFrame(
                {
                    "scenario": "highway",
                    "route_seed": 0,
                    "metric": ["kept", "any_collision/tp", "any_collision/fn"],
                    "value": [1.0, tp, 10.0 - tp],
                }
            )
            for seed, tp in enumerate([5.0, 7.0, 6.0])  # recall 0.5, 0.7, 0.6
        }
    }
    alone = report.wide_strings(report.build_table(cfg.ablation, only), cfg.ablation, latex=False)
    assert alone.loc["RaWMPC (proposals + selection)", ("any_collision/recall", "ours")] == (
        "0.600 [0.352, 0.848]"
    )
    verdicts = {
        c["than"][0]: c["verdict"]
        for c in report.claim_verdicts(cfg.ablation, runs)
        if c["metric"] == "Collision"
    }
    # 66.7, 100 and 66.7 points fewer: the routes' sampling (741 points^2 a seed on average)
    # floors the seeds' variance (370), and the interval [-145, -10] lies below 0.
    assert verdicts["random_candidates"] == "reproduced"
    (mean, low, high), *_ = next(
        c["differences"]
        for c in report.claim_verdicts(cfg.ablation, runs)
        if c["metric"] == "Collision" and c["than"] == ["random_candidates"]
    )
    # Seeds 0 and 2: route differences [-1, -1, 0] (variance 1/3, in points 1e4 / 3) over 3
    # routes, 1e4 / 9 each; seed 1: [-1, -1, -1], none. The floor is their mean, 741.
    sampling = (1e4 / 9 + 0.0 + 1e4 / 9) / 3
    half = stats.t.ppf(0.975, 2) * np.sqrt(sampling / 3)
    assert mean == pytest.approx(-700 / 9) and (low, high) == (
        pytest.approx(mean - half),
        pytest.approx(mean + half),
    )


def test_collisions_per_km_are_a_rate_per_seed_with_lower_better_verdicts() -> None:
    cfg = sweep_cfg("ablation=quality")

    def run(collisions: list[float], metres: list[float]) -> pd.DataFrame:
        n = len(collisions)
        return pd.DataFrame(
            {
                "scenario": "highway",
                "route_seed": [*range(n), *range(n)],
                "metric": ["collision"] * n + ["progress_m"] * n,
                "value": [*collisions, *metres],
            }
        )

    runs = {  # rawmpc: 1 collision per km on every seed; random candidates: 4
        "rawmpc": {s: run([1, 0], [400.0, 600.0]) for s in range(3)},
        "random_candidates": {s: run([1, 1], [250.0, 250.0]) for s in range(3)},
        "proposer_alone": {s: run([0, 1], [500.0, 250.0 * (s + 1)]) for s in range(3)},
    }
    per_seed = report.cell(runs["proposer_alone"], "CollisionPerKm")
    assert per_seed.mean == pytest.approx(np.mean([1000 / 750, 1000 / 1000, 1000 / 1250]))
    assert per_seed.n == 3
    single = report.cell({0: runs["rawmpc"][0]}, "CollisionPerKm")  # one seed: Poisson's interval
    assert (single.mean, single.low, single.high) == pytest.approx(
        tuple(1000 * v for v in poisson_rate(1, 1000.0))
    )
    assert "CollisionPerKm" in cfg.ablation.metrics
    verdicts = {
        c["than"][0]: c["verdict"]
        for c in report.claim_verdicts(cfg.ablation, runs)
        if c["metric"] == "CollisionPerKm"
    }
    assert verdicts["random_candidates"] == "reproduced"  # 3 per km fewer on every seed


def test_an_event_column_a_run_has_no_counts_for_is_missing_not_an_error() -> None:
    run = pd.DataFrame(
        {
            "scenario": "highway",
            "route_seed": 0,
            "metric": ["kept", "any_collision/tp", "any_collision/fn"],
            "value": [1.0, 3.0, 1.0],
        }
    )  # stored before the per-step-ahead histograms existed
    assert report.seed_value(run, "any_collision/recall") == pytest.approx(0.75)
    assert np.isnan(report.seed_value(run, "any_collision/auroc_k1"))


def run_sweep(tmp_path: Path, *overrides: str, wait: bool = True) -> subprocess.Popen:
    command = [
        sys.executable,
        "-m",
        "rawmpc_lit.sweep",
        "scale=smoke",
        f"sweep_dir={tmp_path / 'sweep'}",
        f"report.out_dir={tmp_path / 'reports'}",
        *overrides,
    ]
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    process = subprocess.Popen(
        command,
        cwd=tmp_path,
        env=env,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    if wait:
        _, err = process.communicate(timeout=900)
        assert process.returncode == 0, err[-3000:]
    return process


@pytest.mark.slow
def test_smoke_sweep_of_an_ablation_ends_in_a_report_of_real_numbers(tmp_path) -> None:
    run_sweep(tmp_path, "ablation=horizon", "ablation.row=h1,h5", "seed=0")  # joblib, 2 jobs
    reports = tmp_path / "reports"
    table = pd.read_csv(reports / "horizon.csv")
    assert set(table.row) == {"h1", "h5"} and set(table.metric) == {"DS", "SR"}
    assert np.isfinite(table["mean"]).all() and (table["paper"] > 0).all()
    text = (reports / "horizon.md").read_text()
    assert "H=1" in text and "## Claims" in text
    made = next(line for line in text.splitlines() if line.startswith("Made with"))
    assert made.startswith("Made with `python -m rawmpc_lit.sweep ")
    assert "ablation.row=h1,h5" in made
    assert "Routes: highway 1 a training seed (route seeds 10000–10000)" in text
    assert "\\toprule" in (reports / "horizon.tex").read_text()
    assert (reports / "figures" / "horizon.png").stat().st_size > 5_000


@pytest.mark.slow
def test_smoke_quality_check_compares_every_candidate_source_on_one_training(tmp_path) -> None:
    shrink = ["eval.routes=1", "eval.events.episodes=1", "seed=0"]
    run_sweep(tmp_path, "ablation=quality", *shrink)  # joblib: two rows train at once
    table = pd.read_csv(tmp_path / "reports" / "quality.csv")
    plain = {"rawmpc", "random_candidates", "proposer_alone"}
    checked = {f"{row}_{check}" for row in plain for check in ("map_check", "traffic_check")}
    checked_only = {
        "rawmpc_mixed_map_check",
        "rawmpc_half_random_map_check",
        "proposer_mean_map_check",
    }
    kinematic = {f"{row}_kinematic_check" for row in plain}
    more_labels = {"rawmpc_more_labels", "proposer_alone_more_labels"}
    fitted_steer = {"rawmpc_fitted_steer", "proposer_alone_fitted_steer"}
    assert set(table.row) == plain | checked | checked_only | kinematic | more_labels | {
        "rawmpc_mixed",
        *fitted_steer,
    }
    collision = table[table.metric == "Collision"]
    assert ((collision["mean"] >= 0) & (collision["mean"] <= 100)).all()
    assert (table[table.metric == "Collision"]["n"] == 2).all()  # highway + construction zone
    stages = sorted(
        p.parent.parent.name for p in Path(os.environ["RAWMPC_CACHE"]).glob("*/*/done.json")
    )
    # One world model for all 20 rows; labels and a proposer for the plain rows, for the
    # map-checked, for the map- and traffic-checked, for the same with the kinematic ego, for the
    # same with more labelled states, and for the kinematic ego with more labels (whose proposer
    # fits steer in the world model's units).
    assert stages == ["labels_stage"] * 6 + ["proposer_stage"] * 6 + ["world_model_stage"], stages
    per_km = table[table.metric == "CollisionPerKm"]
    assert len(per_km) == 20 and (per_km["mean"] >= 0).all()  # every row drove some metres
    text = (tmp_path / "reports" / "quality.md").read_text()
    assert "not a paper table" in text and text.count("- **") == 16  # all sixteen claims judged


@pytest.mark.slow
def test_a_killed_sweep_reruns_only_what_is_missing(tmp_path) -> None:
    args = ["ablation=horizon", "ablation.row=h1,h5,h10", "seed=0", "hydra/launcher=basic"]
    process = run_sweep(tmp_path, *args, wait=False)
    store_path = tmp_path / "sweep" / "results.sqlite"
    kill_when(  # once a first run is filed
        process,
        lambda: store_path.exists() and len(ResultStore(store_path).frame().run_id.unique()) >= 1,
        timeout=300,
    )
    before = ResultStore(store_path).frame()
    cache = Path(os.environ["RAWMPC_CACHE"])
    stamps = {p: p.stat().st_mtime_ns for p in cache.glob("*/*/done.json")}
    run_sweep(tmp_path, *args)
    after = ResultStore(store_path).frame()
    assert sorted(after.run_id.unique()) == [f"horizon/{r}/seed0" for r in ("h1", "h10", "h5")]
    assert not after.duplicated(["run_id", "scenario", "route_seed", "metric"]).any()
    kept = after.merge(before, on=["run_id", "scenario", "route_seed", "metric"])
    assert len(kept) == len(before) and (kept.value_x == kept.value_y).all()  # nothing redone
    assert all(p.stat().st_mtime_ns == t for p, t in stamps.items())  # no stage retrained
    assert after.groupby("run_id").size().nunique() == 1  # every run complete


@pytest.mark.slow
@pytest.mark.skipif(not PROC.exists(), reason="reads processes from /proc")
def test_a_terminated_sweep_stops_its_workers(tmp_path) -> None:
    process = run_sweep(tmp_path, "ablation=horizon", "ablation.row=h1,h5", "seed=0", wait=False)
    returncode, survivors = survivors_of_sigterm(process, lambda: children(process.pid), least=2)
    assert returncode != 0  # interrupted, not finished
    assert not survivors, "joblib workers outlived the sweep"


def test_latex_table_compiles_with_a_tex_engine(tmp_path) -> None:
    engine = shutil.which("pdflatex") or shutil.which("tectonic")
    if engine is None:
        pytest.skip("no TeX engine (pdflatex or tectonic) installed")
    runs = fake_runs({"h10": [[80, 90], [70, 75]], "h1": [[50, 60], [40, 45]]})
    cfg = sweep_cfg("ablation=horizon")
    table = report.build_table(cfg.ablation, runs)
    body = report.wide_strings(table, cfg.ablation, latex=True).rename_axis(index=None)
    tex = body.style.to_latex(hrules=True, multicol_align="c")
    doc = tmp_path / "t.tex"
    doc.write_text(
        "\\documentclass{article}\\usepackage{booktabs}\\begin{document}" + tex + "\\end{document}"
    )
    args = (
        [engine, "-interaction=nonstopmode", doc.name]
        if "pdflatex" in engine
        else [engine, doc.name]
    )
    result = subprocess.run(args, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stdout[-2000:]


@pytest.mark.slow
def test_optuna_search_runs_three_trials_and_resumes(tmp_path) -> None:
    common = ["hparams_search=interaction", "scale=smoke", f"sweep_dir={tmp_path / 'search'}"]
    command = [sys.executable, "-m", "rawmpc_lit.sweep", *common]
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT)}
    for trials in (2, 3):
        subprocess.run(
            [*command, f"hparams_search.n_trials={trials}"],
            cwd=tmp_path,
            env=env,
            check=True,
            capture_output=True,
        )
        storage = f"sqlite:///{tmp_path / 'search' / 'optuna.db'}"
        study = optuna.load_study(study_name="interaction", storage=storage)
        done = [t for t in study.trials if t.state.is_finished()]
        assert len(done) == trials
        if trials == 2:
            first = [t.params for t in done]
    assert [t.params for t in done[:2]] == first  # resumed, not restarted
    for t in done:  # each trial trained and was evaluated in a directory of its own
        trial_dir = tmp_path / "search" / "trials" / f"trial{t.number}"
        assert (trial_dir / "summary.json").is_file()
        assert (trial_dir / "eval" / "summary.md").is_file()


def test_optuna_trials_get_their_own_run_and_eval_dirs(tmp_path) -> None:
    common = ["hparams_search=interaction", f"sweep_dir={tmp_path}"]
    dirs = []
    for number in (0, 1):
        cfg = compose_sweep([*common, *trial_overrides(compose_sweep(common), number)])
        dirs.append((cfg.run_id, Path(cfg.run_dir), Path(cfg.eval.out_dir)))
    assert dirs[0] == (
        "search/interaction/trial0",
        tmp_path / "trials" / "trial0",
        tmp_path / "trials" / "trial0" / "eval",
    )
    assert all(a != b for a, b in zip(*dirs, strict=True))


@pytest.mark.slow
def test_wandb_offline_logs_the_report(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("WANDB_MODE", "offline")
    cfg = sweep_cfg("ablation=horizon", "logger=wandb", f"wandb.dir={tmp_path / 'wandb'}")
    store = ResultStore(tmp_path / "r.sqlite")
    for row, seed, ds in (("h10", 0, 80.0), ("h1", 0, 50.0)):
        key = RouteKey(f"horizon/{row}/seed{seed}", "rawmpc", "x", "highway", 10_000)
        store.add(key, {"driving_score": ds, "success": 1.0})
    cfg.results, cfg.report.out_dir = str(tmp_path / "r.sqlite"), str(tmp_path / "reports")
    report.write_report(cfg)
    assert list((tmp_path / "wandb" / "wandb").glob("offline-run-*"))
