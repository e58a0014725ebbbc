"""Risk-aware interaction: the mode schedule, soft selection and candidate sampling."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from helpers import BEV_SHAPE

from rawmpc_lit.env.action import ACTION_HIGH, ACTION_LOW
from rawmpc_lit.planning.candidates import CandidateSampler, lane_change_pulse
from rawmpc_lit.planning.interaction import (
    MODES,
    EpsilonSchedule,
    SoftSelection,
    draw_mode,
    mode_probabilities,
)

DRAWS = 20_000


def within(observed: int, p: float, n: int = DRAWS, sigmas: float = 4.0) -> bool:
    """Binomial tolerance: |observed - n p| <= 4 standard deviations (+1 for p in {0, 1})."""
    return abs(observed - n * p) <= sigmas * np.sqrt(n * p * (1 - p)) + 1


def test_schedule_is_linear_between_its_ends() -> None:
    schedule = EpsilonSchedule()
    assert schedule.at(0.0) == (1.0, 0.0)
    assert schedule.at(1.0) == pytest.approx((0.0, 0.3))
    assert schedule.at(0.25) == pytest.approx((0.75, 0.075))
    assert schedule.at(7.0) == schedule.at(1.0)  # clamped


@pytest.mark.parametrize("progress", [0.0, 0.3, 0.7, 1.0])
@pytest.mark.parametrize("sampling", ["risk_aware", "eps_greedy", "random"])
def test_mode_frequencies_follow_the_schedule(progress: float, sampling: str) -> None:
    """Tolerance: each mode's count lies within 4 binomial standard deviations of n*p."""
    eps1, eps2 = EpsilonSchedule().at(progress)
    expected = {
        "risk_aware": {"rand": eps1, "bad": (1 - eps1) * eps2, "good": (1 - eps1) * (1 - eps2)},
        "eps_greedy": {"rand": eps1, "bad": 0.0, "good": 1 - eps1},
        "random": {"rand": 1.0, "bad": 0.0, "good": 0.0},
    }[sampling]
    assert mode_probabilities(eps1, eps2, sampling) == pytest.approx(expected)
    rng = np.random.default_rng(int(progress * 10))
    draws = 5_000
    drawn = [draw_mode(rng, eps1, eps2, sampling) for _ in range(draws)]
    for mode in MODES:
        count = drawn.count(mode)
        assert within(count, expected[mode], n=draws), (mode, count, expected[mode])


def test_unknown_sampling_is_rejected() -> None:
    with pytest.raises(ValueError, match="unknown sampling"):
        mode_probabilities(0.5, 0.1, "greedy")


COSTS = np.array([3.0, -1.0, 0.5, 8.0, 2.0, -0.5, 6.0, 7.5, 1.0, 4.0])


def test_good_samples_the_bottom_k_softly() -> None:
    selection = SoftSelection(k=3, tau_good=0.5)
    probs = selection.probabilities(COSTS, "good", np.zeros(10, dtype=bool))
    pool = [1, 5, 2]  # the three cheapest
    weights = np.exp(-COSTS[pool] / 0.5)
    np.testing.assert_allclose(probs[pool], weights / weights.sum())
    assert probs.sum() == pytest.approx(1.0) and not probs[np.setdiff1d(range(10), pool)].any()
    rng = np.random.default_rng(0)
    counts = np.bincount(
        [selection.select(COSTS, "good", np.zeros(10, bool), rng) for _ in range(DRAWS)],
        minlength=10,
    )
    assert set(np.flatnonzero(counts)) <= set(pool)
    assert all(within(counts[i], probs[i]) for i in pool)


def test_bad_samples_the_top_k_without_degenerate_ones() -> None:
    selection = SoftSelection(k=4, tau_bad=1.0)
    degenerate = np.zeros(10, dtype=bool)
    degenerate[7] = True  # the second most costly is degenerate
    probs = selection.probabilities(COSTS, "bad", degenerate)
    pool = [3, 6, 9]  # top-4 = 3, 7, 6, 9; 7 filtered
    weights = np.exp(COSTS[pool] / 1.0)
    np.testing.assert_allclose(probs[pool], weights / weights.sum())
    assert probs[7] == 0.0 and probs.sum() == pytest.approx(1.0)
    rng = np.random.default_rng(1)
    counts = np.bincount(
        [selection.select(COSTS, "bad", degenerate, rng) for _ in range(DRAWS)], minlength=10
    )
    assert set(np.flatnonzero(counts)) <= set(pool)
    assert all(within(counts[i], probs[i]) for i in pool)


def test_bad_falls_back_to_rand_when_the_whole_top_k_is_degenerate() -> None:
    selection = SoftSelection(k=2)
    degenerate = np.zeros(10, dtype=bool)
    degenerate[[3, 7]] = True
    np.testing.assert_allclose(selection.probabilities(COSTS, "bad", degenerate), np.full(10, 0.1))


def test_rand_is_uniform() -> None:
    np.testing.assert_allclose(
        SoftSelection().probabilities(COSTS, "rand", np.zeros(10, bool)), 0.1
    )


def test_candidates_are_smooth_in_range_manoeuvres() -> None:
    sampler = CandidateSampler()
    plans = sampler.sample(500, 10, np.random.default_rng(0))
    assert plans.shape == (500, 10, 3) and plans.dtype == np.float32
    assert (plans >= ACTION_LOW).all() and (plans <= ACTION_HIGH).all()
    assert sampler.degenerate(plans).mean() < 0.05  # the sampler itself makes few degenerate ones
    assert (plans[..., 2].mean(axis=1) > 0.6).any()  # stops
    assert (plans[..., 1].mean(axis=1) > 0.6).any()  # accelerations
    # Temporally smooth: consecutive steps are far closer than independent draws.
    step_change = np.abs(np.diff(plans, axis=1)).mean()
    shuffled = plans[:, np.random.default_rng(1).permutation(10)]
    assert step_change < np.abs(plans[:, :, None] - shuffled[:, None]).mean()


def test_a_lane_change_steers_from_its_first_step_and_back() -> None:
    np.testing.assert_allclose(
        lane_change_pulse(0.1, 4), 0.1 * np.sqrt(0.5) * np.array([1, 1, -1, -1]), atol=1e-12
    )
    np.testing.assert_allclose(
        lane_change_pulse(-0.06, 3), [-0.06 * np.sqrt(0.75), 0, 0.06 * np.sqrt(0.75)], atol=1e-12
    )
    for steps in (3, 4, 5):  # steer and counter-steer cancel: the heading ends where it began
        assert abs(lane_change_pulse(0.08, steps).sum()) < 1e-12


def test_sampled_lane_changes_steer_their_way_at_the_step_an_agent_executes() -> None:
    quiet = CandidateSampler(steer_noise=0.0, pedal_noise=0.0)
    first = quiet.sample(600, 10, np.random.default_rng(0))[:, 0, 0]  # left is negative steer
    low, high = quiet.lane_change_steer
    left, right = first < 0, first > 0
    assert left.sum() > 50 and right.sum() > 50  # both manoeuvres are drawn (1/6 of 600 each)
    assert (np.abs(first[left | right]) >= low * np.sin(np.pi / 5) - 1e-6).all()
    assert (np.abs(first) <= high).all()
    assert ((first == 0) | left | right).all() and (first == 0).sum() > 300  # the other four


def test_degenerate_filter() -> None:
    sampler = CandidateSampler(jump_threshold=0.5)
    smooth = np.tile([0.0, 0.3, 0.0], (1, 5, 1)).astype(np.float32)
    jumpy = smooth.copy()
    jumpy[0, 2, 0] = 0.8  # steering jumps by 0.8
    both = smooth.copy()
    both[0, :, 1:] = 0.9  # full throttle and full brake at once
    assert sampler.degenerate(np.concatenate([smooth, jumpy, both])).tolist() == [False, True, True]


def test_the_collecting_agent_advances_the_schedule_as_it_collects() -> None:
    from helpers import preset

    from rawmpc_lit.agents.interaction import RiskAwareInteraction
    from rawmpc_lit.env.driving import DEFAULT_EVENT_WEIGHTS
    from rawmpc_lit.models import WorldModel

    agent = RiskAwareInteraction(
        WorldModel(preset("smoke")), DEFAULT_EVENT_WEIGHTS, horizon=2, num_samples=4
    )
    agent.progress, agent.progress_per_frame = 0.5, 0.01
    obs = {"bev": np.zeros((3, *BEV_SHAPE), np.float32), "ego": np.zeros((3, 7), np.float32)}
    for step in range(4):
        actions = agent(obs, {"time": np.full(3, 0.5 * step)})
        assert actions.shape == (3, 3)
    assert agent.progress == pytest.approx(0.5 + 4 * 3 * 0.01)
    assert sum(agent.mode_counts.values()) == 3 * 2  # one draw per env and segment of 2 steps


class RecordingSelection(SoftSelection):
    """Soft selection that notes the mode of every draw and the candidate it picked."""

    def __init__(self) -> None:
        super().__init__()
        object.__setattr__(self, "draws", [])

    def select(self, costs, mode, degenerate, rng) -> int:
        chosen = super().select(costs, mode, degenerate, rng)
        self.draws.append((mode, chosen, costs.copy()))
        return chosen


@pytest.mark.parametrize(
    ("eps2", "executed", "contrast"), [(0.0, "good", "bad"), (1.0, "bad", "good")]
)
def test_branches_run_a_candidate_of_the_contrasting_mode_from_the_same_state(
    eps2: float, executed: str, contrast: str
) -> None:
    from helpers import preset

    from rawmpc_lit.agents.interaction import RiskAwareInteraction
    from rawmpc_lit.env.driving import DEFAULT_EVENT_WEIGHTS
    from rawmpc_lit.models import WorldModel

    class NoneDegenerate(CandidateSampler):  # the bad pool never falls back to rand
        def degenerate(self, candidates: np.ndarray) -> np.ndarray:
            return np.zeros(len(candidates), dtype=bool)

    torch.manual_seed(0)
    model = WorldModel(preset("smoke"))
    obs = {"bev": np.zeros((2, *BEV_SHAPE), np.float32), "ego": np.zeros((2, 7), np.float32)}
    selection = RecordingSelection()
    agent = RiskAwareInteraction(
        model, DEFAULT_EVENT_WEIGHTS, horizon=2, num_samples=12,
        schedule=EpsilonSchedule(0.0, 0.0, eps2, eps2), selection=selection,
        sampler=NoneDegenerate(), branch_probability=1.0,
    )  # fmt: skip
    for step in range(4):
        actions = agent(obs, {"time": np.full(2, 0.5 * step)})
        # A branch per env at each segment start (every 2 steps), none in between.
        assert sorted(agent.branch_requests) == ([0, 1] if step % 2 == 0 else [])
        for env, plan in agent.branch_requests.items():
            assert plan.shape == (2, 3)
            assert not np.allclose(plan[0], actions[env])  # 12 candidates: the pools are apart
    modes = [mode for mode, _, _ in selection.draws]
    assert modes == [executed, contrast] * 4  # 2 envs x 2 segments, each draw then its contrast
    for mode, chosen, costs in selection.draws:
        ranked = np.argsort(costs, kind="stable")
        pool = ranked[:5] if mode == "good" else ranked[::-1][:5]
        assert chosen in pool
    assert agent.mode_counts[f"branch_{contrast}"] == 4

    # Without branches, the draws are the paper's: the same plans, seed for seed.
    plain, zero = (
        RiskAwareInteraction(model, DEFAULT_EVENT_WEIGHTS, horizon=2, num_samples=12, seed=3, **kw)
        for kw in ({}, {"branch_probability": 0.0})
    )
    for step in range(3):
        info = {"time": np.full(2, 0.5 * step)}
        np.testing.assert_array_equal(plain(obs, info), zero(obs, info))
        assert zero.branch_requests == {}
