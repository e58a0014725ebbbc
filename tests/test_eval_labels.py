"""The pseudo-label readings (``rawmpc_lit.eval.labels``): known inputs, known answers."""

from __future__ import annotations

import json

import pytest
import torch

from rawmpc_lit.eval.labels import (
    channel_spread,
    contested_states,
    cost_gaps,
    label_scores,
    main,
)

H = 4


def _plans(state_means: torch.Tensor, noise: torch.Tensor) -> torch.Tensor:
    """``(S, N, H, 3)`` plans: each state's mean broadcast over its candidates, plus ``noise``."""
    return state_means[:, None, None, None] + noise


def test_identical_cheapest_plans_are_all_explained_by_the_state() -> None:
    gen = torch.Generator().manual_seed(0)
    states, candidates, top = 50, 20, 5
    plans = torch.randn(states, candidates, H, 3, generator=gen)
    plans[:, :top] = torch.randn(states, 1, H, 3, generator=gen)  # the cheapest agree
    scores = channel_spread(plans, top)
    for channel in scores.values():
        assert channel["within"] == pytest.approx(0.0, abs=1e-12)
        assert channel["explainable"] == pytest.approx(1.0)
        assert channel["concentration"] == pytest.approx(0.0, abs=1e-12)
        assert channel["between"] > 0.5


def test_plans_unrelated_to_the_state_leave_nothing_to_explain() -> None:
    """iid unit-variance plans: between ~ 0 (its estimate's SE about 0.2 * sqrt(2 / S) / sqrt(H)
    ~ 0.003 for S = 4000), within ~ 1, concentration ~ 1."""
    gen = torch.Generator().manual_seed(1)
    plans = torch.randn(4000, 10, H, 3, generator=gen)
    for channel in channel_spread(plans, 5).values():
        assert channel["within"] == pytest.approx(1.0, abs=0.03)
        assert channel["explainable"] == pytest.approx(0.0, abs=0.03)
        assert channel["concentration"] == pytest.approx(1.0, abs=0.03)


def test_equal_state_and_draw_variance_explain_half() -> None:
    """A state mean of variance 1 plus a draw of variance 1: half the variance is the state's."""
    gen = torch.Generator().manual_seed(2)
    states = 4000
    plans = _plans(torch.randn(states, generator=gen), torch.randn(states, 10, H, 3, generator=gen))
    for channel in channel_spread(plans, 5).values():
        assert channel["between"] == pytest.approx(1.0, abs=0.1)
        assert channel["explainable"] == pytest.approx(0.5, abs=0.03)


def test_constant_plans_have_no_share() -> None:
    scores = channel_spread(torch.zeros(3, 6, H, 3), 2)
    assert scores["steer"] == {
        "within": 0.0,
        "between": 0.0,
        "explainable": None,
        "concentration": None,
    }


@pytest.mark.parametrize("top, states", [(1, 5), (7, 5), (3, 1)])
def test_spread_refuses_a_top_or_state_count_it_cannot_read(top: int, states: int) -> None:
    with pytest.raises(ValueError, match="top"):
        channel_spread(torch.zeros(states, 6, H, 3), top)


def test_cost_gaps_of_evenly_spaced_costs() -> None:
    costs = torch.arange(11.0).repeat(4, 1)
    costs[3] = 2.0  # a state without a range of costs is left out
    assert cost_gaps(costs, 5) == pytest.approx({"gap_second": 0.1, "gap_top": 0.4})
    assert cost_gaps(torch.ones(2, 11), 5) == {"gap_second": None, "gap_top": None}


def test_contested_states_are_the_quarter_whose_median_costs_most_above_the_best() -> None:
    costs = torch.zeros(8, 5)
    costs[:, 2] = torch.tensor([1.0, 9.0, 2.0, 3.0, 8.0, 0.5, 4.0, 5.0])  # C_median - C_1
    assert contested_states(costs).tolist() == [1, 4]
    assert len(contested_states(torch.zeros(3, 5))) == 2  # never fewer than 2


def test_contested_readings_are_those_of_the_contested_states_alone() -> None:
    """The contested quarter's cheapest plans agree, the calm states' are iid: the contested
    readings are all the state's, the readings of all states are not."""
    gen = torch.Generator().manual_seed(4)
    states, candidates, top = 400, 10, 5
    plans = torch.randn(states, candidates, H, 3, generator=gen)
    costs = torch.arange(float(candidates)).repeat(states, 1)
    contested = torch.arange(0, states, 4)
    costs[contested] *= 10.0
    plans[contested, :top] = torch.randn(len(contested), 1, H, 3, generator=gen)
    scores = label_scores({"plans": plans, "costs": costs}, top)
    alone = label_scores({"plans": plans[contested], "costs": costs[contested]}, top)
    assert scores["contested"] == {
        key: value
        for key, value in alone.items()
        if key not in ("states", "candidates", "contested")
    }
    for channel in ("steer", "throttle", "brake"):
        assert scores["contested"][channel]["explainable"] == pytest.approx(1.0)
        # all states: within 3/4, between about 1/4 of the contested means' 1 + 3/4 of 0
        assert scores[channel]["explainable"] == pytest.approx(0.25, abs=0.1)


def test_label_scores_refuse_expert_labels() -> None:
    with pytest.raises(ValueError, match="no costs"):
        label_scores({"plans": torch.zeros(4, 1, H, 3)}, 5)


def _run_dir(tmp_path, name: str, r2: float | None):
    gen = torch.Generator().manual_seed(3)
    run = tmp_path / name
    run.mkdir()
    costs, _ = torch.sort(torch.rand(8, 10, generator=gen), dim=1)
    plans = torch.randn(8, 10, H, 3, generator=gen)
    torch.save({"frame": torch.arange(8), "plans": plans, "costs": costs}, run / "labels.pt")
    if r2 is not None:
        stages = {"stages": {"proposer_stage": {"val_steer_r2": r2}}}
        (run / "summary.json").write_text(json.dumps(stages))
    return run


def test_command_reads_runs_and_gives_their_interval(tmp_path, capsys) -> None:
    a, b = _run_dir(tmp_path, "a", 0.1), _run_dir(tmp_path, "b", None)
    out = tmp_path / "labels.json"
    assert main(["--run", str(a), str(b), "--top", "3", "--out", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data == json.loads(capsys.readouterr().out)
    assert data["runs"][str(a)]["proposer_steer_r2"] == 0.1
    assert data["runs"][str(b)]["proposer_steer_r2"] is None
    assert data["runs"][str(a)]["states"] == 8 and data["runs"][str(a)]["candidates"] == 10
    # the same labels in both runs: the interval has no width; one r2: no interval
    gap = data["runs"][str(a)]["gap_second"]
    assert data["over_runs"]["gap_second"] == pytest.approx([gap, gap, gap])
    assert data["over_runs"]["proposer_steer_r2"] == [0.1, None, None]


def test_command_refuses_a_run_without_labels(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(["--run", str(tmp_path)])
    assert stop.value.code == 2
    assert f"{tmp_path} holds no proposer labels: it lacks labels.pt" in capsys.readouterr().err
