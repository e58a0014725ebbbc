"""The simulated power of the floored paired comparison (``python -m rawmpc_lit.power``)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import fake_metric_runs

from rawmpc_lit import power, report


def test_the_simulated_bound_is_the_reports_floored_interval() -> None:
    rng = np.random.default_rng(3)
    a, b = rng.random((5, 4, 30)) < 0.2, rng.random((5, 4, 30)) < 0.4
    highs = power.floored_upper_bounds(a, b)
    for draw in range(5):
        runs = fake_metric_runs({"a": a[draw].tolist(), "b": b[draw].tolist()}, "collision")
        _, _, high = report.floored_difference(runs["a"], runs["b"], "Collision")
        assert highs[draw] * 100 == pytest.approx(high)  # the report's interval is in points


def test_power_is_small_without_a_gap_and_full_with_a_wide_one() -> None:
    # A 95% two-sided interval lies below 0 by chance at most 2.5% of the time where the rows are
    # alike (the floor only widens it); over 2000 draws the share's standard error is at most
    # 0.0035, so a share above 0.025 + 3 x 0.0035 says the interval is too narrow.
    assert power.power(0.05, 0.05, seeds=4, routes=60, draws=2000) < 0.025 + 3 * 0.0035
    assert power.power(0.0, 0.5, seeds=4, routes=60, draws=200) == 1.0
    # More routes per seed find a given gap more often.
    few, many = (power.power(0.01, 0.03, 6, n, draws=2000) for n in (60, 480))
    assert few < many


def test_the_command_prints_a_row_per_plan_and_refuses_bad_rates(capsys) -> None:
    # No route of a collides and every one of b's, or none of either: always a gap, never one.
    for rates, found in ((["0.0", "1.0"], "1.00"), (["0.0", "0.0"], "0.00")):
        argv = ["--rates", *rates, "--seeds", "3", "4", "--routes", "20", "--draws", "50"]
        assert power.main(argv) == 0
        rows = [line for line in capsys.readouterr().out.splitlines() if line.startswith("| ")]
        assert rows[1:] == [f"| 3 | 20 | {found} |", f"| 4 | 20 | {found} |"]
    for bad in (["--rates", "1.5", "0.1"], ["--rates", "0.1", "0.2", "--seeds", "1"]):
        with pytest.raises(SystemExit):
            power.main(bad)
