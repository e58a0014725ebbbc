"""Intervals used by the expert benchmark, against known answers."""

from __future__ import annotations

import numpy as np
import pytest

from rawmpc_lit.bench.expert import rate
from rawmpc_lit.eval.metrics import mean_ci, wilson


def test_wilson_interval_known_values() -> None:
    low, high = wilson(5, 20)  # textbook Wilson 95% interval for 5/20
    assert low == pytest.approx(0.1119, abs=1e-3)
    assert high == pytest.approx(0.4687, abs=1e-3)
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    assert rate(0, 20) == "0/20 [0%, 16%]"


def test_mean_ci_known_values() -> None:
    mean, low, high = mean_ci(np.array([1.0, 2.0, 3.0, 4.0]))
    assert mean == 2.5
    half = 3.182446 * np.std([1, 2, 3, 4], ddof=1) / 2  # t(0.975, 3) * s / sqrt(4)
    assert (low, high) == (pytest.approx(2.5 - half), pytest.approx(2.5 + half))
    assert mean_ci(np.array([7.0, 7.0])) == (7.0, 7.0, 7.0)
    assert mean_ci(np.array([100.0, 100.0, 90.0]), bounds=(0.0, 100.0))[2] == 100.0


@pytest.mark.slow
def test_expert_bench_quick_runs_every_scenario() -> None:
    from rawmpc_lit.bench.expert import run
    from rawmpc_lit.env import SCENARIOS

    results = run(quick=True)
    assert results["routes"] == 2
    assert sum(key.endswith(".completion") for key in results) == len(SCENARIOS)
