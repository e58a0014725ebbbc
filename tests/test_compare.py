"""Two sweep rows compared by seed across stores (``python -m rawmpc_lit.compare``)."""

from __future__ import annotations

import pytest

from rawmpc_lit import compare
from rawmpc_lit.eval.store import ResultStore, RouteKey


def file_row(path, run: str, per_seed: dict[int, list[float]], scenario: str = "highway") -> None:
    """Routes of sweep row ``run`` (``<ablation>/<row>``) in ``scenario``: seed -> each route's
    driving score."""
    store = ResultStore(path)
    for seed, scores in per_seed.items():
        for route, score in enumerate(scores):
            key = RouteKey(f"{run}/seed{seed}", "rawmpc", "cfg", scenario, 10_000 + route)
            store.add(key, {"driving_score": score, "collision": float(score < 50)})


def test_rows_of_two_stores_are_paired_over_their_common_seeds(tmp_path, capsys) -> None:
    a, b = tmp_path / "a.sqlite", tmp_path / "b.sqlite"
    file_row(a, "quality/new", {0: [80, 40], 1: [60, 60], 2: [90, 90]})
    file_row(b, "quality/old", {0: [70, 30], 1: [50, 50], 3: [0, 0]})  # seed 3: a has none
    argv = ["--a", str(a), "quality/new", "--b", str(b), "quality/old", "--columns", "DS"]
    assert compare.main([*argv, "Collision"]) == 0
    out = capsys.readouterr().out
    ds = next(line for line in out.splitlines() if line.startswith("| DS"))
    # Seeds 0 and 1 only: a = 60, 60 against b = 50, 50, a gain of 10 on each seed.
    assert "| 60.0 [60.0, 60.0] " in ds and "| 50.0 [50.0, 50.0] " in ds
    assert "| 10.0 [10.0, 10.0] " in ds and ds.rstrip().endswith("2 |")
    collision = next(line for line in out.splitlines() if line.startswith("| Collision "))
    assert "| 25.0 [" in collision and "| 0.0 [0.0, 0.0] " in collision  # 50, 0 % each


def test_the_routes_floor_widens_an_interval_the_seeds_agree_on_by_chance(tmp_path, capsys) -> None:
    store = tmp_path / "r.sqlite"
    # Four seeds, each 1 collision in 4 routes against 2 (scores under 50 collide): -25 points
    # on every seed. The routes' sampling gives a seed's difference a standard error of 25
    # points (paired differences [0, -1, 0, 0]), so over four seeds 12.5, times t(3) 3.18.
    file_row(store, "quality/new", {seed: [0, 90, 90, 90] for seed in range(4)})
    file_row(store, "quality/old", {seed: [0, 0, 90, 90] for seed in range(4)})
    argv = ["--a", str(store), "quality/new", "--b", str(store), "quality/old"]
    assert compare.main([*argv, "--columns", "Collision"]) == 0
    line = next(x for x in capsys.readouterr().out.splitlines() if x.startswith("| Collision"))
    assert "| -25.0 [-25.0, -25.0] | -25.0 [-64.8, 14.8] |" in line


def test_routes_where_only_one_row_collided_get_an_exact_sign_test(tmp_path, capsys) -> None:
    store = tmp_path / "r.sqlite"
    # Scores under 50 collide; the last route's score tells the seeds apart. Seeds 0-3: route 0
    # collides under both, route 1 under old only (4 routes, p = 2 / 2^4); seed 4, which old
    # lacks, is not paired.
    file_row(store, "quality/new", {seed: [0, 90, 90 + seed] for seed in range(5)})
    file_row(store, "quality/old", {seed: [0, 0, 90 + seed] for seed in range(4)})
    argv = ["--a", str(store), "quality/new", "--b", str(store), "quality/old"]
    assert compare.main([*argv, "--columns", "Collision", "DS"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "| 0 / 4 (p 0.12) " in next(x for x in lines if x.startswith("| Collision"))
    assert "| –    " in next(x for x in lines if x.startswith("| DS"))  # not a share of routes
    # Per seed: route 0 under old only, route 1 under both, route 2 under mixed only.
    file_row(store, "quality/mixed", {seed: [90, 0, 0 + seed] for seed in range(4)})
    argv[2] = "quality/mixed"
    assert compare.main([*argv, "--columns", "Collision"]) == 0
    assert "| 4 / 4 (p 1) " in capsys.readouterr().out
    # Two rows whose seeds each reproduce one run (a rule-based driver's): its routes count once.
    file_row(store, "quality/rule_new", {seed: [0, 90, 90] for seed in range(4)})
    file_row(store, "quality/rule_old", {seed: [0, 0, 90] for seed in range(4)})
    argv[2], argv[5] = "quality/rule_new", "quality/rule_old"
    assert compare.main([*argv, "--columns", "Collision"]) == 0
    assert "| 0 / 1 (p 1) " in capsys.readouterr().out


def test_route_seeds_keep_only_the_routes_in_their_range(tmp_path, capsys) -> None:
    store = tmp_path / "r.sqlite"
    # Route seeds 10000-10003; a's last two routes score 20 above b's, its first two 0.
    file_row(store, "quality/new", {0: [50, 50, 70, 90], 1: [60, 60, 40, 80], 2: [10]})
    file_row(store, "quality/old", {0: [50, 50, 50, 70], 1: [60, 60, 20, 60], 2: [10]})
    argv = ["--a", str(store), "quality/new", "--b", str(store), "quality/old", "--columns", "DS"]
    # Seed 2 holds route 10000 only: it is paired in the first two routes, not the last two.
    for first, stop, gain, seeds in (("10002", "10004", "20.0", 2), ("10000", "10002", "0.0", 3)):
        assert compare.main([*argv, "--route-seeds", first, stop]) == 0
        out = capsys.readouterr().out
        assert f"route seeds: {first} to {int(stop) - 1}" in out
        ds = next(line for line in out.splitlines() if line.startswith("| DS"))
        assert f"| {gain} [{gain}, {gain}] " in ds and ds.rstrip().endswith(f"{seeds} |")
    with pytest.raises(SystemExit):
        compare.main([*argv, "--route-seeds", "10002", "10002"])
    assert "holds no seed" in capsys.readouterr().err


def test_scenarios_keep_only_their_routes(tmp_path, capsys) -> None:
    store = tmp_path / "r.sqlite"
    # On the highway a scores 20 above b, in the construction zone 10 below: 5 above over both.
    file_row(store, "quality/new", {0: [70, 70], 1: [80, 80]})
    file_row(store, "quality/old", {0: [50, 50], 1: [60, 60]})
    file_row(store, "quality/new", {0: [40, 40], 1: [50, 50]}, "construction_zone")
    file_row(store, "quality/old", {0: [50, 50], 1: [60, 60]}, "construction_zone")
    argv = ["--a", str(store), "quality/new", "--b", str(store), "quality/old", "--columns", "DS"]
    for scenarios, gain in ((["highway"], "20.0"), (["construction_zone"], "-10.0"), ([], "5.0")):
        assert compare.main([*argv, *(["--scenarios", *scenarios] if scenarios else [])]) == 0
        out = capsys.readouterr().out
        assert (f"scenarios: {', '.join(scenarios)}\n" in out) == bool(scenarios)
        ds = next(line for line in out.splitlines() if line.startswith("| DS"))
        assert f"| {gain} [{gain}, {gain}] " in ds
    with pytest.raises(SystemExit):
        compare.main([*argv, "--scenarios", "merge"])
    assert "has no routes of ['merge']" in capsys.readouterr().err


def test_the_command_names_what_it_cannot_compare(tmp_path, capsys) -> None:
    a = tmp_path / "a.sqlite"
    file_row(a, "quality/new", {0: [80], 1: [60]})
    file_row(a, "quality/one_seed", {0: [80]})
    for argv, says in (
        (["--b", str(a), "quality/old"], "holds no runs of 'quality/old'; it holds ["),
        (["--b", str(tmp_path / "none.sqlite"), "quality/new"], "no results store at"),
        (["--b", str(tmp_path), "quality/new"], "no results store at"),  # a directory
        (["--b", str(a), "quality/one_seed"], "two common seeds or more"),
    ):
        with pytest.raises(SystemExit):
            compare.main(["--a", str(a), "quality/new", *argv])
        assert says in capsys.readouterr().err
