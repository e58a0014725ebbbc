"""Planning benchmark: one predictive-control decision with the world model and with the oracle.

``decision_ms``: median wall time of a decision (N candidates, horizon H) with the ``laptop``
world model on the CPU; ``map_check_ratio``, ``vehicle_check_ratio``, ``braking_check_ratio``
and ``clearance_map_check_ratio``: the same decision under ``planner.map_check``,
``planner.vehicle_check``, the latter with ``planner.vehicle_check_braking=3``, or the former
with ``planner.check_clearance=0.5`` (a wider footprint, more points) over the plain one (same
model and state, timed alternately); ``oracle_decision_ms``: the same decision
by simulator copies, same state;
``model_gflops``: analytic FLOPs of a decision over its time; ``matmul_gflops``: a large fp32
matrix product on the same threads; ``efficiency`` = their ratio, at ``paper`` size.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

import torch

from rawmpc_lit.env import make_env
from rawmpc_lit.env.driving import DEFAULT_EVENT_WEIGHTS
from rawmpc_lit.env.raster import RasterSpec
from rawmpc_lit.lit.windows import drive_episode
from rawmpc_lit.models import WorldModel
from rawmpc_lit.models.config import scale_preset
from rawmpc_lit.models.flops import decision_flops
from rawmpc_lit.planning import History, LearnedPredictor, OraclePredictor, PredictiveController
from rawmpc_lit.planning.checked import CheckedPredictor
from rawmpc_lit.planning.map_check import StaticMapCheck
from rawmpc_lit.planning.vehicle_check import VehicleCheck

UNITS = {
    "decision_ms": "ms (median, target <= 30)",
    "map_check_ratio": "x the plain decision (median ratio, same process)",
    "vehicle_check_ratio": "x the plain decision (median ratio, same process)",
    "braking_check_ratio": "x the plain decision (median ratio, same process)",
    "clearance_map_check_ratio": "x the plain decision (median ratio, same process)",
    "oracle_decision_ms": "ms (median)",
    "speedup": "x (target >= 50)",
    "laptop_gflops": "GFLOP/s achieved (laptop)",
    "model_gflops": "GFLOP/s achieved (paper size)",
    "paper_decision_ms": "ms (median)",
    "matmul_gflops": "GFLOP/s (fp32 matmul)",
    "efficiency": "model / matmul (target >= 0.4)",
}

CANDIDATES, HORIZON = 10, 10


def observed_history(env, steps: int) -> tuple[History, Any]:
    """Drive the expert until ``steps`` observations form the history."""
    episode = drive_episode(env, lambda obs, info: info["expert_action"], steps - 1, seed=0)

    def as_batch(key: str) -> torch.Tensor:
        return torch.from_numpy(episode[key]).float()[None]

    return History(as_batch("bev"), as_batch("ego"), as_batch("actions")), env


def candidates(n: int, horizon: int, seed: int = 0) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    steer = (torch.rand(1, n, horizon, 1, generator=g) - 0.5) * 0.2
    return torch.cat([steer, torch.rand(1, n, horizon, 2, generator=g)], dim=-1)


def time_decisions(controller: PredictiveController, context, plans: torch.Tensor, repeats: int):
    controller.plan(context, plans)  # warm-up
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        controller.plan(context, plans)
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def check_ratio(
    plain: PredictiveController, checked, context, plans: torch.Tensor, repeats: int
) -> float:
    """Median time of a decision with the ``checked`` predictor over the ``plain`` one's, the two
    timed alternately."""
    controller = PredictiveController(checked, DEFAULT_EVENT_WEIGHTS)
    ratios = [
        time_decisions(controller, context, plans, 3) / time_decisions(plain, context, plans, 3)
        for _ in range(max(1, repeats // 6))
    ]
    return statistics.median(ratios)


def matmul_gflops(size: int = 1024, repeats: int = 20) -> float:
    a, b = torch.randn(size, size), torch.randn(size, size)
    a @ b
    start = time.perf_counter()
    for _ in range(repeats):
        a @ b
    return 2 * size**3 * repeats / (time.perf_counter() - start) / 1e9


def run(quick: bool = False) -> dict[str, Any]:
    torch.manual_seed(0)
    repeats, oracle_repeats, paper_repeats = (3, 1, 1) if quick else (50, 3, 3)
    env = make_env("rawmpc/highway-v0", {"expert_in_info": True})
    laptop = scale_preset("laptop")
    history, env = observed_history(env, laptop.history)
    plans = candidates(CANDIDATES, HORIZON)
    predictor = LearnedPredictor(WorldModel(laptop))
    learned = PredictiveController(predictor, DEFAULT_EVENT_WEIGHTS)
    sensor = RasterSpec.from_config(env.unwrapped.config["observation"])
    step_seconds = 1.0 / env.unwrapped.config["policy_frequency"]
    oracle = PredictiveController(OraclePredictor(), DEFAULT_EVENT_WEIGHTS)
    decision = time_decisions(learned, history, plans, repeats)
    ratios = {
        name: check_ratio(learned, CheckedPredictor(predictor, [check]), history, plans, repeats)
        for name, check in (
            ("map_check_ratio", StaticMapCheck(sensor)),
            ("vehicle_check_ratio", VehicleCheck(sensor, step_seconds)),
            ("braking_check_ratio", VehicleCheck(sensor, step_seconds, braking=3.0)),
            ("clearance_map_check_ratio", StaticMapCheck(sensor, clearance=0.5)),
        )
    }
    oracle_decision = time_decisions(oracle, env, plans, oracle_repeats)

    paper = scale_preset("paper")
    paper_history, _ = observed_history(
        make_env("rawmpc/highway-v0", {"expert_in_info": True}), paper.history
    )
    paper_ctl = PredictiveController(LearnedPredictor(WorldModel(paper)), DEFAULT_EVENT_WEIGHTS)
    paper_decision = time_decisions(paper_ctl, paper_history, plans, paper_repeats)
    paper_gflops = decision_flops(paper, CANDIDATES, HORIZON) / paper_decision / 1e9
    reference = matmul_gflops()
    return {
        "decision_ms": 1e3 * decision,
        **ratios,
        "oracle_decision_ms": 1e3 * oracle_decision,
        "speedup": oracle_decision / decision,
        "laptop_gflops": decision_flops(laptop, CANDIDATES, HORIZON) / decision / 1e9,
        "paper_decision_ms": 1e3 * paper_decision,
        "model_gflops": paper_gflops,
        "matmul_gflops": reference,
        "efficiency": paper_gflops / reference,
        "threads": torch.get_num_threads(),
    }
