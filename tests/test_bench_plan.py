"""The plan benchmark runs and ends with one JSON line; FLOP counting, against a hand count."""

from __future__ import annotations

import json

import pytest
from helpers import preset

from rawmpc_lit.bench.__main__ import main
from rawmpc_lit.models.flops import decision_flops


def test_flops_grow_with_candidates_and_horizon_as_counted() -> None:
    cfg = preset("smoke")
    one = decision_flops(cfg, candidates=1, horizon=1)
    # Rolling out one more step for one more candidate adds exactly one step's work per candidate.
    two_steps = decision_flops(cfg, candidates=1, horizon=2)
    assert two_steps > one
    per_step_per_candidate = decision_flops(cfg, 2, 1) - one
    assert decision_flops(cfg, 3, 1) - decision_flops(cfg, 2, 1) == per_step_per_candidate
    d, tb, layers = cfg.d_model, cfg.block_tokens, cfg.layers
    ff = cfg.ff_mult * d
    layer = 2 * (tb * (4 * d * d + 2 * d * ff) + 2 * tb * cfg.history * tb * d)
    head = 2 * cfg.state_tokens * d * d
    p, s = cfg.visual_tokens, cfg.state_tokens
    seg = 2 * (4 * p * d * d + 2 * cfg.num_classes * d * d)
    events = 2 * (2 * s * d * d + cfg.num_events * s * d)
    ego = 2 * (cfg.ego_tokens * d * d + 4 * d)
    assert per_step_per_candidate == layers * layer + head + seg + events + ego


@pytest.mark.slow
def test_bench_plan_quick_json(capsys) -> None:
    assert main(["plan", "--quick", "--json"]) == 0
    results = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in (
        "decision_ms",
        "map_check_ratio",
        "vehicle_check_ratio",
        "oracle_decision_ms",
        "speedup",
        "model_gflops",
        "matmul_gflops",
        "efficiency",
    ):
        assert results[key] > 0, key
