"""The plan benchmark runs and ends with one JSON line; its analytic FLOP count, against torch's
count of a decision."""

from __future__ import annotations

import json

import pytest
import torch
from helpers import preset
from torch.utils.flop_counter import FlopCounterMode, sdpa_flop_count

from rawmpc_lit.bench.__main__ import main
from rawmpc_lit.bench.plan import candidates
from rawmpc_lit.models import WorldModel
from rawmpc_lit.models.config import scale_preset
from rawmpc_lit.models.flops import decision_flops


def test_flops_grow_with_candidates_and_horizon_as_counted() -> None:
    cfg = preset("smoke")
    one = decision_flops(cfg, candidates=1, horizon=1)
    # Rolling out one more step for one more candidate adds exactly one step's work per candidate.
    assert decision_flops(cfg, candidates=1, horizon=2) > one
    per_step_per_candidate = decision_flops(cfg, 2, 1) - one
    assert decision_flops(cfg, 3, 1) - decision_flops(cfg, 2, 1) == per_step_per_candidate


def cpu_attention_flops(query_shape, key_shape, value_shape, *args, **kwargs) -> int:
    """torch's count for attention, given to its CPU kernel, which it has no formula for."""
    return sdpa_flop_count(query_shape, key_shape, value_shape)


def test_the_analytic_count_matches_torchs_count_of_a_decision() -> None:
    """torch's ``FlopCounterMode`` counts the matrix products and convolutions that one decision
    of the ``laptop`` world model runs (10 candidates, H = 10); the analytic count, which leaves
    element-wise work out, is within 5 % of it."""
    torch.manual_seed(0)
    cfg = scale_preset("laptop")
    model = WorldModel(cfg).eval()
    h, size = cfg.history, cfg.raster_size
    bev, ego = torch.rand(1, h, cfg.bev_channels, size, size), torch.rand(1, h, 7)
    actions = torch.rand(1, h - 1, 3)
    mapping = {torch.ops.aten._scaled_dot_product_flash_attention_for_cpu: cpu_attention_flops}
    with FlopCounterMode(display=False, custom_mapping=mapping) as counter:
        model.predict(bev, ego, actions, candidates(10, 10))
    counted = counter.get_total_flops()
    assert counted == pytest.approx(decision_flops(cfg, 10, 10), rel=0.05)


@pytest.mark.slow
def test_bench_plan_quick_json(capsys) -> None:
    assert main(["plan", "--quick", "--json"]) == 0
    results = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in (
        "decision_ms",
        "map_check_ratio",
        "vehicle_check_ratio",
        "braking_check_ratio",
        "clearance_map_check_ratio",
        "oracle_decision_ms",
        "speedup",
        "model_gflops",
        "matmul_gflops",
        "efficiency",
    ):
        assert results[key] > 0, key
