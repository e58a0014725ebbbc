"""Candidate action sequences: segment-wise, temporally smooth manoeuvres (paper Sec. 3.2.2).

Each of the ``N`` candidates is one sustained manoeuvre over the ``H`` steps of a segment — keep
the lane, change lane left or right, accelerate, brake, or stop — with temporally correlated
noise on top (an AR(1) process), clipped to the action box. ``degenerate`` flags the sequences
the bad set must not keep: excessive jumps between consecutive steps, or throttle and brake
pressed hard together.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rawmpc_lit.env.action import ACTION_HIGH, ACTION_LOW

MANOEUVRES = ("keep_lane", "lane_left", "lane_right", "accelerate", "brake", "stop")


def lane_change_pulse(amplitude: float, steps: int) -> np.ndarray:
    """The steering of a lane change over ``steps`` policy steps: one period of a sine sampled at
    the middle of each step, towards the new lane (the sign of ``amplitude``) for the first half
    and back for the second, so the heading ends where it began. The first step steers already:
    a receding-horizon agent executes only the first step(s) of the sequence it picks."""
    return amplitude * np.sin(2 * np.pi * (np.arange(steps) + 0.5) / steps)


@dataclass(frozen=True)
class CandidateSampler:
    steer_noise: float = 0.03
    pedal_noise: float = 0.08
    correlation: float = 0.7
    """AR(1) coefficient of the noise from one step to the next."""
    lane_change_steer: tuple[float, float] = (0.04, 0.12)
    lane_change_steps: tuple[int, int] = (3, 5)
    """Duration of the steering pulse of a lane change [policy steps]."""
    jump_threshold: float = 0.5
    """A change of any control by more than this between two steps is degenerate."""

    def sample(self, n: int, horizon: int, rng: np.random.Generator) -> np.ndarray:
        """``(n, horizon, 3)`` candidate sequences."""
        kinds = rng.integers(len(MANOEUVRES), size=n)
        plans = np.stack([self._manoeuvre(MANOEUVRES[k], horizon, rng) for k in kinds])
        noise = self._smooth_noise(n, horizon, rng) * np.array(
            [self.steer_noise, self.pedal_noise, self.pedal_noise]
        )
        return np.clip(plans + noise, ACTION_LOW, ACTION_HIGH).astype(np.float32)

    def _manoeuvre(self, kind: str, horizon: int, rng: np.random.Generator) -> np.ndarray:
        plan = np.zeros((horizon, 3))
        if kind in ("keep_lane", "lane_left", "lane_right"):
            plan[:, 1] = rng.uniform(0.1, 0.5)
        if kind in ("lane_left", "lane_right"):
            steps = int(rng.integers(self.lane_change_steps[0], self.lane_change_steps[1] + 1))
            amplitude = rng.uniform(*self.lane_change_steer) * (-1 if kind == "lane_left" else 1)
            pulse = lane_change_pulse(amplitude, steps)[:horizon]
            plan[: len(pulse), 0] = pulse
        if kind == "accelerate":
            plan[:, 1] = rng.uniform(0.6, 1.0)
        if kind == "brake":
            plan[:, 2] = rng.uniform(0.2, 0.5)
        if kind == "stop":
            plan[:, 2] = rng.uniform(0.6, 1.0)
        return plan

    def _smooth_noise(self, n: int, horizon: int, rng: np.random.Generator) -> np.ndarray:
        rho = self.correlation
        shocks = rng.standard_normal((n, horizon, 3))
        noise = np.empty_like(shocks)
        noise[:, 0] = shocks[:, 0]
        for k in range(1, horizon):
            noise[:, k] = rho * noise[:, k - 1] + np.sqrt(1 - rho**2) * shocks[:, k]
        return noise

    def degenerate(self, plans: np.ndarray) -> np.ndarray:
        """``(n,)`` whether each ``(n, H, 3)`` sequence is degenerate (see module docstring)."""
        jumps = np.abs(np.diff(plans, axis=1)).max(axis=(1, 2)) if plans.shape[1] > 1 else 0.0
        conflicting = ((plans[..., 1] > 0.5) & (plans[..., 2] > 0.5)).any(axis=1)
        return (jumps > self.jump_threshold) | conflicting
