"""Counting a sweep's evaluated items: per run, and the seeds complete in every row."""

from __future__ import annotations

import pandas as pd
import pytest

from rawmpc_lit.eval.progress import complete_seeds, item_counts, main
from rawmpc_lit.eval.store import ResultStore, RouteKey


def _file(store: ResultStore, run: str, routes: int, config: str = "h") -> None:
    for seed in range(10_000, 10_000 + routes):
        for scenario in ("highway", "construction_zone"):
            store.add(
                RouteKey(run, "agent", config, scenario, seed),
                {"collision": 0.0, "route_completion": 50.0},
            )
    store.mark_evaluated(run, config)


@pytest.fixture
def store(tmp_path) -> ResultStore:
    store = ResultStore(tmp_path / "r.sqlite")
    _file(store, "q/a/seed10", 3)
    _file(store, "q/b/seed10", 3)
    _file(store, "q/a/seed11", 3)
    _file(store, "q/b/seed11", 2)  # seed 11 is not complete in row b
    _file(store, "q/a/seed12", 3)  # seed 12 lacks row b
    _file(store, "q/a/seed13", 3)
    _file(store, "q/b/seed13", 4)  # more than asked: another plan
    _file(store, "other/x/seed10", 3)
    return store


def test_items_are_counted_per_run_over_its_current_configuration(store) -> None:
    _file(store, "q/a/seed10", 5, config="old")  # an earlier configuration, no longer current
    store.mark_evaluated("q/a/seed10", "h")
    counts = item_counts(store, ("q/",))
    assert counts.to_dict() == {
        "q/a/seed10": 6,
        "q/a/seed11": 6,
        "q/a/seed12": 6,
        "q/a/seed13": 6,
        "q/b/seed10": 6,
        "q/b/seed11": 4,
        "q/b/seed13": 8,
    }
    assert len(item_counts(store)) == 8


def test_a_seed_is_complete_only_with_every_row_at_the_items_asked(store) -> None:
    counts = item_counts(store, ("q/",))
    assert complete_seeds(counts, 6) == {10: ["q/a/seed10", "q/b/seed10"]}
    assert complete_seeds(counts, 4) == {}
    assert complete_seeds(counts, 6, rows=["q/a"]) == {
        10: ["q/a/seed10"],
        11: ["q/a/seed11"],
        12: ["q/a/seed12"],
        13: ["q/a/seed13"],
    }
    only_a = counts[counts.index.str.startswith("q/a/")]
    assert complete_seeds(only_a, 6, rows=["q/a", "q/b"]) == {}  # row b has not begun
    with pytest.raises(ValueError, match="not of the form"):
        complete_seeds(pd.Series({"q/a/seed10": 6, "q/a": 6}), 6)


def test_the_command_prints_counts_and_the_complete_seeds_runs(store, capsys) -> None:
    assert main([str(store.path), "--runs", "q/", "--items", "6"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert "q/b/seed11\t4" in lines
    assert lines[-3:] == ["seeds with every row at 6 items: 10", "q/a/seed10", "q/b/seed10"]
    assert not any("50.0" in line or "0.0" in line for line in lines)  # no metric is shown


@pytest.mark.parametrize(
    "args",
    [["missing.sqlite"], ["STORE", "--runs", "none/"], ["STORE", "--items", "0"]],
)
def test_the_command_refuses_what_it_cannot_count(store, args) -> None:
    args = [str(store.path) if arg == "STORE" else arg for arg in args]
    with pytest.raises(SystemExit):
        main(args)
