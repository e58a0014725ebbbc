"""The collecting agent of risk-aware interactive training (paper Sec. 3.2.2).

A policy for ``ParallelCollector``: at the start of each segment of ``H`` steps it draws a mode
(rand / bad / good, from the epsilon schedule at the current training progress), samples
``num_samples`` smooth candidates, ranks them with the current world model's cost (Eq. 6) and
softly selects one to execute for the whole segment. ``rand`` needs no ranking, so the world model
only runs for the other modes.

Counterfactual branches (ours; ``branch_probability``, 0 in the paper): at a segment start, with
this probability, the agent also asks the collector to run another of the same candidates from
the same state in a copy of the env, drawn in the contrasting mode (``bad`` if the executed one
is ``rand`` or ``good``; ``good`` if it is ``bad``). The buffer then holds one state under two
actions, a risky and a safer one: what tells the event head *which* action collides.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import torch

from rawmpc_lit.agents.history import HistoryTracker
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.planning.candidates import CandidateSampler
from rawmpc_lit.planning.cost import risk_aware_cost
from rawmpc_lit.planning.interaction import EpsilonSchedule, SoftSelection, draw_mode
from rawmpc_lit.planning.predictors import LearnedPredictor


class RiskAwareInteraction:
    def __init__(
        self,
        model: WorldModel,
        weights: Mapping[str, float],
        horizon: int,
        num_samples: int = 50,
        sampling: str = "risk_aware",
        schedule: EpsilonSchedule | None = None,
        selection: SoftSelection | None = None,
        sampler: CandidateSampler | None = None,
        seed: int = 0,
        branch_probability: float = 0.0,
        terminal_events: Sequence[str] = (),
    ) -> None:
        if not 0.0 <= branch_probability <= 1.0:
            raise ValueError(f"branch_probability must be in [0, 1], got {branch_probability}")
        self.predictor = LearnedPredictor(model)
        self.weights = dict(weights)
        self.terminal_events = tuple(terminal_events)
        self.horizon, self.num_samples, self.sampling = horizon, num_samples, sampling
        self.schedule = schedule or EpsilonSchedule()
        self.selection = selection or SoftSelection()
        self.sampler = sampler or CandidateSampler()
        self.rng = np.random.default_rng(seed)
        self.progress = 0.0
        """Share of the online budget spent, in [0, 1] (drives the epsilon schedule)."""
        self.progress_per_frame = 0.0
        """How much ``progress`` advances per collected frame (1 / online budget), so that the
        schedule moves on within a collection too."""
        self.mode_counts: Counter[str] = Counter()
        self.branch_probability = branch_probability
        self.branch_requests: dict[int, np.ndarray] = {}
        """``env -> plan`` of the branches asked for at the last call (read by the collector)."""
        self._history: HistoryTracker | None = None
        self._plans: np.ndarray | None = None
        self._step: np.ndarray | None = None

    def __call__(self, obs: dict[str, np.ndarray], info: dict[str, Any]) -> np.ndarray:
        n = len(obs["ego"])
        self.branch_requests = {}
        new_episode = np.asarray(info["time"]) == 0.0
        if self._history is None or self._history.num_envs != n:
            self._history = HistoryTracker(n, self.predictor.model.cfg.history)
            self._plans = np.zeros((n, self.horizon, 3), dtype=np.float32)
            self._step = np.zeros(n, dtype=np.int64)
            new_episode = np.ones(n, dtype=bool)
        self._history.observe(obs["bev"], obs["ego"], new_episode)
        self._step[new_episode] = 0
        replan = np.flatnonzero(self._step % self.horizon == 0)
        if len(replan):
            self._replan(replan)
        actions = self._plans[np.arange(n), self._step % self.horizon]
        self._step += 1
        self.progress = min(1.0, self.progress + n * self.progress_per_frame)
        self._history.act(actions)
        return actions

    def _replan(self, envs: np.ndarray) -> None:
        eps1, eps2 = self.schedule.at(self.progress)
        modes = [draw_mode(self.rng, eps1, eps2, self.sampling) for _ in envs]
        self.mode_counts.update(modes)
        candidates = np.stack(
            [self.sampler.sample(self.num_samples, self.horizon, self.rng) for _ in envs]
        )
        branching = np.zeros(len(envs), dtype=bool)
        if self.branch_probability > 0:  # no draw otherwise: the paper's stream stays as it is
            branching = self.rng.random(len(envs)) < self.branch_probability
        ranked = [i for i, mode in enumerate(modes) if mode != "rand" or branching[i]]
        costs = np.zeros((len(envs), self.num_samples))
        if ranked:
            history = self._history.batch(envs[ranked])
            prediction = self.predictor.predict_candidates(
                history, torch.from_numpy(candidates[ranked])
            )
            goal = self.predictor.goal(history)
            cost = risk_aware_cost(
                goal,
                prediction.displacement,
                prediction.events,
                self.weights,
                terminal=self.terminal_events,
            )
            costs[ranked] = cost.total.numpy()
        for row, (env, mode) in enumerate(zip(envs, modes, strict=True)):
            degenerate = self.sampler.degenerate(candidates[row])
            chosen = self.selection.select(costs[row], mode, degenerate, self.rng)
            self._plans[env] = candidates[row, chosen]
            if branching[row]:
                contrast = "good" if mode == "bad" else "bad"
                other = self.selection.select(costs[row], contrast, degenerate, self.rng)
                self.branch_requests[int(env)] = candidates[row, other]
                self.mode_counts[f"branch_{contrast}"] += 1
