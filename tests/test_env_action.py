"""The (steer, throttle, brake) mapping onto highway-env's kinematic controls."""

from __future__ import annotations

import numpy as np
import pytest

from rawmpc_lit.env import make_env, validate_action


@pytest.fixture
def action_type(highway):
    highway.reset(seed=0)
    return highway.unwrapped.action_type


@pytest.mark.parametrize(
    ("action", "acceleration", "steering"),
    [
        ([0.0, 1.0, 0.0], 3.0, 0.0),
        ([0.0, 0.0, 1.0], -8.0, 0.0),
        ([0.0, 0.5, 0.25], 1.5 - 2.0, 0.0),
        ([1.0, 0.0, 0.0], 0.0, np.pi / 4),
        ([-0.5, 0.0, 0.0], 0.0, -np.pi / 8),
    ],
)
def test_mapping(action_type, action, acceleration, steering) -> None:
    controls = action_type.to_controls(np.array(action))
    assert controls["acceleration"] == pytest.approx(acceleration)
    assert controls["steering"] == pytest.approx(steering)


def test_out_of_range_values_are_clipped() -> None:
    np.testing.assert_array_equal(validate_action([3.0, -1.0, 7.0]), [1.0, 0.0, 1.0])
    np.testing.assert_array_equal(validate_action([-2.0, 2.0, -0.5]), [-1.0, 1.0, 0.0])


@pytest.mark.parametrize(
    ("action", "named"),
    [
        ([np.nan, 0, 0], "steer=nan"),
        ([0, np.inf, 0], "throttle=inf"),
        ([0, 0, -np.inf], "brake=-inf"),
    ],
)
def test_non_finite_values_raise_naming_them(action, named) -> None:
    with pytest.raises(ValueError, match=named):
        validate_action(action)


def test_wrong_shape_raises() -> None:
    with pytest.raises(ValueError, match="shape"):
        validate_action([0.0, 1.0])


def test_bad_action_is_rejected_before_the_simulator_moves(highway) -> None:
    highway.reset(seed=0)
    ego = highway.unwrapped.vehicle
    before, time_before = ego.position.copy(), highway.unwrapped.time
    with pytest.raises(ValueError, match="throttle=nan"):
        highway.step(np.array([0.0, np.nan, 0.0]))
    np.testing.assert_array_equal(ego.position, before)
    assert highway.unwrapped.time == time_before


def test_from_controls_inverts_to_controls(action_type) -> None:
    for action in ([0.3, 0.7, 0.0], [-0.9, 0.0, 0.4], [0.0, 0.0, 0.0]):
        controls = action_type.to_controls(np.array(action))
        back = action_type.from_controls(controls["acceleration"], controls["steering"])
        np.testing.assert_allclose(back, action, atol=1e-6)


def test_throttle_and_brake_move_the_ego(highway) -> None:
    highway.reset(seed=0)
    speed = highway.unwrapped.vehicle.speed
    highway.step(np.array([0.0, 1.0, 0.0]))
    faster = highway.unwrapped.vehicle.speed
    assert faster == pytest.approx(speed + 3.0 * 0.5, abs=1e-6)  # 0.5 s at 3 m/s²
    for _ in range(10):
        highway.step(np.array([0.0, 0.0, 1.0]))
    assert highway.unwrapped.vehicle.speed == 0.0  # brakes to a stop, never reverses


def test_limits_come_from_config() -> None:
    env = make_env("rawmpc/highway-v0", {"action": {"max_acceleration": 2.0, "max_braking": 4.0}})
    env.reset(seed=0)
    controls = env.unwrapped.action_type.to_controls(np.array([0.0, 1.0, 1.0]))
    assert controls["acceleration"] == pytest.approx(2.0 - 4.0)
    env.close()
