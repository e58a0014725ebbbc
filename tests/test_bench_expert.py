"""The expert benchmark: its printed rates and a quick run."""

from __future__ import annotations

import pytest

from rawmpc_lit.bench.expert import rate


def test_rate_prints_the_count_and_its_wilson_interval() -> None:
    """The interval itself is tested against known answers in ``test_eval_metrics``."""
    assert rate(5, 20) == "5/20 [11%, 47%]"  # Wilson's 95% interval for 5/20: 0.1119, 0.4687
    assert rate(0, 20) == "0/20 [0%, 16%]"
    assert rate(10, 10) == "10/10 [72%, 100%]"


@pytest.mark.slow
def test_expert_bench_quick_runs_every_scenario() -> None:
    from rawmpc_lit.bench.expert import run
    from rawmpc_lit.env import SCENARIOS

    results = run(quick=True)
    assert results["routes"] == 2
    assert sum(key.endswith(".completion") for key in results) == len(SCENARIOS)
