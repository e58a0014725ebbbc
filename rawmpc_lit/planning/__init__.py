"""Cost (Eq. 6), predictive control (Eq. 1) and the predictors it rolls candidates out with."""

from rawmpc_lit.planning.controller import Plan, PredictiveController
from rawmpc_lit.planning.cost import CostBreakdown, horizon_weights, progress, risk_aware_cost
from rawmpc_lit.planning.predictors import History, LearnedPredictor, OraclePredictor

__all__ = [
    "CostBreakdown",
    "History",
    "LearnedPredictor",
    "OraclePredictor",
    "Plan",
    "PredictiveController",
    "horizon_weights",
    "progress",
    "risk_aware_cost",
]
