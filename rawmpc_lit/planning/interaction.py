"""Risk-aware interaction (paper Sec. 3.2.2): which candidate the collecting agent executes.

At the start of each segment a mode is drawn — ``rand`` w.p. eps1, ``bad`` w.p. (1-eps1)*eps2,
``good`` w.p. (1-eps1)*(1-eps2) — with eps1 annealed 1 -> 0 and eps2 raised 0 -> 0.3 linearly
over training. Given the candidates' costs under the current world model, ``rand`` picks
uniformly, ``good`` samples the bottom-K with P ∝ exp(-C/tau_g), ``bad`` the top-K without the
degenerate ones with P ∝ exp(C/tau_b) (when all K are degenerate it falls back to ``rand``).
The sampling ablation (Table 5): ``eps_greedy`` never draws ``bad``; ``random`` always ``rand``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MODES = ("rand", "bad", "good")
SAMPLINGS = ("risk_aware", "eps_greedy", "random")


@dataclass(frozen=True)
class EpsilonSchedule:
    eps1_start: float = 1.0
    eps1_end: float = 0.0
    eps2_start: float = 0.0
    eps2_end: float = 0.3

    def at(self, progress: float) -> tuple[float, float]:
        """(eps1, eps2) at ``progress`` in [0, 1] of the training budget (linear)."""
        p = float(np.clip(progress, 0.0, 1.0))
        return (
            self.eps1_start + p * (self.eps1_end - self.eps1_start),
            self.eps2_start + p * (self.eps2_end - self.eps2_start),
        )


def mode_probabilities(eps1: float, eps2: float, sampling: str) -> dict[str, float]:
    """Eq. 10 (``risk_aware``) and the two ablations of Table 5."""
    if sampling not in SAMPLINGS:
        raise ValueError(f"unknown sampling {sampling!r}; choose one of {SAMPLINGS}")
    if sampling == "random":
        return {"rand": 1.0, "bad": 0.0, "good": 0.0}
    bad = (1 - eps1) * eps2 if sampling == "risk_aware" else 0.0
    return {"rand": eps1, "bad": bad, "good": 1.0 - eps1 - bad}


def draw_mode(rng: np.random.Generator, eps1: float, eps2: float, sampling: str) -> str:
    probs = mode_probabilities(eps1, eps2, sampling)
    return str(rng.choice(MODES, p=[probs[m] for m in MODES]))


@dataclass(frozen=True)
class SoftSelection:
    k: int = 5
    tau_good: float = 0.5
    tau_bad: float = 1.0

    def probabilities(self, costs: np.ndarray, mode: str, degenerate: np.ndarray) -> np.ndarray:
        """Selection probability of every candidate under ``mode``."""
        n = len(costs)
        probs = np.zeros(n)
        order = np.argsort(costs, kind="stable")
        if mode == "good":
            pool, logits = order[: self.k], -costs[order[: self.k]] / self.tau_good
        elif mode == "bad":
            top = order[::-1][: self.k]
            pool = top[~degenerate[top]]
            if not len(pool):
                return self.probabilities(costs, "rand", degenerate)
            logits = costs[pool] / self.tau_bad
        elif mode == "rand":
            return np.full(n, 1.0 / n)
        else:
            raise ValueError(f"unknown mode {mode!r}; choose one of {MODES}")
        weights = np.exp(logits - logits.max())
        probs[pool] = weights / weights.sum()
        return probs

    def select(
        self, costs: np.ndarray, mode: str, degenerate: np.ndarray, rng: np.random.Generator
    ) -> int:
        return int(rng.choice(len(costs), p=self.probabilities(costs, mode, degenerate)))
