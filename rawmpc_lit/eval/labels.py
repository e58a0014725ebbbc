"""``python -m rawmpc_lit.eval.labels --run DIR [DIR ...]``: how much do the proposer's
pseudo-labels say about the state?

The self-evaluation labels (paper Sec. 3.3) rank ``N_s`` random candidates per state by the world
model's cost; the cVAE learns ``A+``, the cheapest, from the state. Where the cost ranks many
candidates about alike, which one comes first is close to a draw among them, and no proposer can
learn more of ``A+`` from the state than the ranking puts there. Read from a finished run's
``labels.pt`` alone (no model, no simulator), with the ``--top`` K cheapest plans of each state
standing for the plans its ``A+`` could as well have been, per action channel (steer, throttle,
brake; each step's value of the H-step plans):

- ``within``: the variance of the K cheapest plans within a state, averaged over the states;
- ``between``: the variance over the states of their K cheapest plans' mean, less what the
  within-state variance adds to a mean of K (``within / K``), at least 0;
- ``explainable``: ``between / (between + within)``, the share of a cheapest plan's variance that
  the state accounts for: with ``A+`` a draw from its state's K cheapest, the R² that a proposer
  that knows each state's mean plan reaches (to compare with the proposer stage's
  ``val_steer_r2``, which ``summary.json`` holds and this prints beside it);
- ``concentration``: ``within`` over the within-state variance of all ``N_s`` candidates (1: the
  ranking's K cheapest are as spread as random candidates; 0: they agree).

And the costs' ``gap_second`` and ``gap_top``: the median over states of how far the second and
the K-th cheapest plan are from the cheapest, as a share of the state's range of costs (near 0:
the ranking barely tells its first plan from the next). Most states are calm, every candidate
about as good, where a flat ranking is no loss; so all of it is read again, as ``contested``, on
the quarter of the states whose median candidate costs the most above their cheapest (where the
ranking has most to tell). With several runs (training seeds), the mean and the 95 % t-interval
over them are printed too.
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import torch

from rawmpc_lit.eval.metrics import mean_ci
from rawmpc_lit.eval.selection import emit_json
from rawmpc_lit.paths import missing_files
from rawmpc_lit.train import stage_summaries

CHANNELS = ("steer", "throttle", "brake")
CHANNEL_METRICS = ("within", "between", "explainable", "concentration")


def channel_spread(plans: torch.Tensor, top: int) -> dict[str, dict[str, float | None]]:
    """Per action channel, ``within``, ``between``, ``explainable`` and ``concentration`` of
    ``plans`` ``(S, N, H, 3)``, each state's plans ordered cheapest first (the module's
    docstring); variances with one degree of freedom removed, averaged over the H steps; a share
    whose denominator is 0 is ``None``."""
    states, candidates = plans.shape[:2]
    if not 2 <= top <= candidates or states < 2:
        raise ValueError(
            f"need 2 <= top <= {candidates} candidates and 2 or more states, got top {top} "
            f"and {states} states"
        )
    best = plans[:, :top].double()
    within = best.var(dim=1).mean(dim=0)  # (H, 3)
    between = (best.mean(dim=1).var(dim=0) - within / top).clamp_min(0.0)
    everything = plans.double().var(dim=1).mean(dim=0)
    out = {}
    for c, name in enumerate(CHANNELS):
        w, b, a = within[:, c].mean(), between[:, c].mean(), everything[:, c].mean()
        out[name] = {
            "within": float(w),
            "between": float(b),
            "explainable": float(b / (b + w)) if b + w > 0 else None,
            "concentration": float(w / a) if a > 0 else None,
        }
    return out


def cost_gaps(costs: torch.Tensor, top: int) -> dict[str, float | None]:
    """``gap_second`` and ``gap_top`` of ``costs`` ``(S, N)``, ascending per state: the median
    over the states with a range of costs of ``(C_2 - C_1) / (C_N - C_1)`` and
    ``(C_K - C_1) / (C_N - C_1)`` (``None`` where no state has one)."""
    costs = costs.double()
    span = costs[:, -1] - costs[:, 0]
    ranged = span > 0
    if not ranged.any():
        return {"gap_second": None, "gap_top": None}
    first, span = costs[ranged, 0], span[ranged]
    return {
        "gap_second": float(((costs[ranged, 1] - first) / span).median()),
        "gap_top": float(((costs[ranged, top - 1] - first) / span).median()),
    }


CONTESTED_SHARE = 0.25
"""The share of the states, those whose median candidate costs most above their cheapest, that
``contested`` reads."""


def contested_states(costs: torch.Tensor) -> torch.Tensor:
    """Indices of the ``CONTESTED_SHARE`` of states (at least 2) with the largest ``C_median -
    C_1`` of ``costs`` ``(S, N)``, ascending per state."""
    contest = costs[:, costs.shape[1] // 2] - costs[:, 0]
    count = max(2, round(CONTESTED_SHARE * len(costs)))
    return torch.argsort(contest, descending=True, stable=True)[:count]


def _readings(plans: torch.Tensor, costs: torch.Tensor, top: int) -> dict:
    return {**cost_gaps(costs, top), **channel_spread(plans, top)}


def label_scores(labels: Mapping[str, torch.Tensor], top: int) -> dict:
    """The module's readings of one run's ``labels`` (``plans`` ``(S, N, H, 3)`` and ``costs``
    ``(S, N)``, cheapest first, as ``lit.labelling.label_states`` saves them), of all states and
    of the ``contested`` ones."""
    if "costs" not in labels:
        raise ValueError("these labels hold no costs (the expert supervision's): nothing to rank")
    plans, costs = labels["plans"], labels["costs"]
    contested = contested_states(costs)
    return {
        "states": int(plans.shape[0]),
        "candidates": int(plans.shape[1]),
        **_readings(plans, costs, top),
        "contested": _readings(plans[contested], costs[contested], top),
    }


def proposer_steer_r2(run: Path) -> float | None:
    """The proposer stage's ``val_steer_r2`` from the run's ``summary.json`` (``None`` without)."""
    return stage_summaries(run).get("proposer_stage", {}).get("val_steer_r2")


def _interval(values: list[float | None]) -> list[float | None]:
    """``[mean, low, high]`` (95 % t-interval) over the runs' values that are there."""
    finite = np.array([v for v in values if v is not None], dtype=float)
    return [None if np.isnan(v) else v for v in mean_ci(finite)]


def _readings_over_runs(per_run: list[dict]) -> dict:
    """``_readings``' ``[mean, low, high]`` over the runs."""
    out: dict = {name: _interval([r[name] for r in per_run]) for name in ("gap_second", "gap_top")}
    for channel in CHANNELS:
        out[channel] = {
            metric: _interval([r[channel][metric] for r in per_run]) for metric in CHANNEL_METRICS
        }
    return out


def over_runs(per_run: list[dict]) -> dict:
    """Every reading's ``[mean, low, high]`` over the runs, the proposer's steer R² and the
    contested states' readings included."""
    return {
        **_readings_over_runs(per_run),
        "proposer_steer_r2": _interval([r["proposer_steer_r2"] for r in per_run]),
        "contested": _readings_over_runs([r["contested"] for r in per_run]),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m rawmpc_lit.eval.labels", description=__doc__)
    parser.add_argument("--run", type=Path, nargs="+", required=True, help="finished run dirs")
    parser.add_argument(
        "--top", type=int, default=5, help="the K cheapest plans a state's A+ stands among"
    )
    parser.add_argument("--out", type=Path, help="also write the JSON here")
    args = parser.parse_args(argv)
    for run in args.run:
        if gone := missing_files(run, ["labels.pt"]):
            parser.error(f"{run} holds no proposer labels: it lacks {', '.join(gone)}")
    per_run = {}
    for run in args.run:
        try:
            scores = label_scores(torch.load(run / "labels.pt", weights_only=True), args.top)
        except ValueError as error:
            parser.error(f"{run}: {error}")
        per_run[str(run)] = {**scores, "proposer_steer_r2": proposer_steer_r2(run)}
    emit_json({"runs": per_run, "over_runs": over_runs(list(per_run.values()))}, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
