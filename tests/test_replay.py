"""Replay windows never cross an episode boundary, also after the ring wraps around."""

from __future__ import annotations

import numpy as np
import pytest
from helpers import BEV_SHAPE

from rawmpc_lit.bench.buffer import save_every_slot
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.windows import as_frames


def frames(episode_id: int, first_step: int, count: int) -> dict[str, np.ndarray]:
    """Frames whose ego vector spells out (episode, step), so windows can be checked."""
    ego = np.zeros((count, 7), dtype=np.float32)
    ego[:, 0] = episode_id
    ego[:, 1] = first_step + np.arange(count)
    return {
        "bev": np.full((count, *BEV_SHAPE), 0.5, dtype=np.float32),
        "seg": np.zeros((count, 64, 64), dtype=np.uint8),
        "ego": ego,
        "events": np.ones((count, 4), dtype=np.float32),
        "actions": np.tile(ego[:, :1], (1, 3)),
    }


def check_windows(buffer: ReplayBuffer, length: int, samples: int = 400) -> None:
    windows = buffer.sample(samples, length, np.random.default_rng(0))
    ego = windows["ego"].numpy()
    assert (ego[:, :, 0] == ego[:, :1, 0]).all(), "a window mixes episodes"
    assert (np.diff(ego[:, :, 1], axis=1) == 1).all(), "a window skips or repeats steps"
    assert windows["actions"].shape == (samples, length - 1, 3)
    np.testing.assert_array_equal(windows["actions"][..., 0].numpy(), ego[:, :-1, 0])
    np.testing.assert_array_equal(buffer.ego[windows["slot"].numpy()], ego)  # where each lies


def test_windows_never_cross_episodes() -> None:
    buffer = ReplayBuffer(capacity=500)
    lengths = np.random.default_rng(1).integers(2, 20, size=30)
    for episode_id, length in enumerate(lengths):
        buffer.add(episode_id, frames(episode_id, 0, int(length)))
    assert len(buffer) == lengths.sum() < 500  # every frame kept: the ring has not wrapped
    check_windows(buffer, length=8)


def test_windows_stay_valid_after_the_ring_wraps() -> None:
    buffer = ReplayBuffer(capacity=50)
    for episode_id in range(12):
        buffer.add(episode_id, frames(episode_id, 0, 9))  # 108 frames through 50 slots
    assert len(buffer) == 50
    check_windows(buffer, length=6)
    starts = buffer.valid_starts(6)
    assert len(starts) > 0 and set(buffer.episode[starts]) <= set(range(6, 12))


def test_an_episode_may_arrive_in_pieces() -> None:
    buffer = ReplayBuffer(capacity=100)
    buffer.add(7, frames(7, 0, 4))
    buffer.add(8, frames(8, 0, 3))
    buffer.add(7, frames(7, 4, 5))  # continues episode 7 after another episode's frames
    # Slots hold 7:0-3, 8:0-2, 7:4-8. A window must be contiguous in slots and in steps, so of
    # the 5-frame windows only the second piece of episode 7 holds one.
    assert len(buffer.valid_starts(5)) == 1
    assert len(buffer.valid_starts(3)) == 2 + 1 + 3
    check_windows(buffer, length=5, samples=10)


def test_warmup_clips_have_no_event_targets() -> None:
    buffer = ReplayBuffer(capacity=20)
    buffer.add(0, frames(0, 0, 10), warmup=True)
    buffer.add(1, frames(1, 0, 10))
    assert not buffer.events[buffer.episode == 0].any()
    assert buffer.events[buffer.episode == 1].all()


def test_errors() -> None:
    with pytest.raises(ValueError, match="capacity"):
        ReplayBuffer(capacity=1)
    buffer = ReplayBuffer(capacity=10)
    buffer.add(0, frames(0, 0, 3))
    with pytest.raises(ValueError, match="no window of 5"):
        buffer.sample(2, 5, np.random.default_rng(0))
    bad = frames(1, 0, 3)
    bad["seg"] = bad["seg"][:2]
    with pytest.raises(ValueError, match="seg"):
        buffer.add(1, bad)


def test_real_episode_round_trip() -> None:
    from rawmpc_lit.env import make_env
    from rawmpc_lit.lit.windows import drive_episode

    env = make_env("rawmpc/highway-v0", {"vehicles_count": 4, "expert_in_info": True})
    episode = drive_episode(env, lambda obs, info: info["expert_action"], 8, seed=0)
    buffer = ReplayBuffer(capacity=100)
    buffer.add(0, as_frames(episode))
    window = buffer.sample(1, len(episode["bev"]), np.random.default_rng(0))
    np.testing.assert_allclose(window["bev"][0].numpy(), episode["bev"], atol=1e-3)
    np.testing.assert_array_equal(window["actions"][0].numpy(), episode["actions"])


def test_padded_windows_repeat_an_episodes_first_and_last_frames_masked() -> None:
    buffer = ReplayBuffer(capacity=100)
    buffer.add(0, frames(0, 0, 6))
    buffer.add(1, frames(1, 0, 6))
    length, lead = 6, 3  # 3 history frames (the anchor is the last), 3 future
    windows = buffer.sample(400, length, np.random.default_rng(0), padded_history=lead)
    ego, mask = windows["ego"].numpy(), windows["mask"].numpy()
    assert (ego[:, :, 0] == ego[:, :1, 0]).all(), "a padded window takes another episode's frames"
    anchor = ego[:, lead - 1, 1]
    assert set(anchor) == set(range(5)), "every frame with a next one anchors a window"
    wanted = anchor[:, None] + np.arange(length) - (lead - 1)
    np.testing.assert_array_equal(ego[:, :, 1], np.clip(wanted, 0, 5))
    np.testing.assert_array_equal(mask, (wanted >= 0) & (wanted <= 5))
    assert (windows["events"].numpy()[~mask] == 0).all()
    assert (windows["events"].numpy()[mask] == 1).all()
    # An action leads only from a frame to the next one of its episode (as the agent's history
    # holds zero actions between the repeated first observations).
    acting = np.diff(ego[:, :, 1], axis=1) == 1
    actions = windows["actions"].numpy()[..., 0]
    np.testing.assert_array_equal(actions, np.where(acting, ego[:, :-1, 0], 0.0))


def test_history_only_padded_windows_are_anchored_on_every_frame() -> None:
    buffer = ReplayBuffer(capacity=100)
    buffer.add(3, frames(3, 0, 4))
    windows = buffer.sample(200, 5, np.random.default_rng(0), padded_history=5)
    assert set(windows["ego"].numpy()[:, -1, 1]) == {0, 1, 2, 3}


def test_history_is_padded_only_at_an_episodes_start() -> None:
    buffer = ReplayBuffer(capacity=8)
    buffer.add(0, frames(0, 0, 10))  # steps 0 and 1 overwritten: 2..9 stored
    windows = buffer.sample(200, 4, np.random.default_rng(0), padded_history=3)
    assert set(windows["ego"].numpy()[:, 2, 1]) == {4, 5, 6, 7, 8}


def test_full_windows_are_unmasked() -> None:
    buffer = ReplayBuffer(capacity=50)
    buffer.add(0, frames(0, 0, 9))
    assert buffer.sample(20, 6, np.random.default_rng(0))["mask"].all()
    with pytest.raises(ValueError, match="padded_history"):
        buffer.sample(2, 6, np.random.default_rng(0), padded_history=7)


def test_a_branch_is_stored_as_its_own_episode_after_the_history_it_starts_from() -> None:
    from rawmpc_lit.env.collector import Branch, Rollout
    from rawmpc_lit.lit.interaction_data import add_rollout

    shape = (2, 4, 4)

    def obs(markers: list[float]) -> dict[str, np.ndarray]:
        ego = np.zeros((len(markers), 7), np.float32)
        ego[:, 0] = markers
        return {
            "bev": np.zeros((len(markers), *shape)),
            "seg": np.zeros((len(markers), 4, 4)),
            "ego": ego,
        }

    main = {key: value[:, None] for key, value in obs([0, 1, 2, 3]).items()}  # 4 steps, 1 env
    actions = np.arange(4, dtype=np.float32)[:, None, None] * np.ones((1, 1, 3), np.float32)
    events = np.zeros((4, 1, 4), np.float32)
    events[2, 0, 1] = 1.0  # on the way into frame 3
    final = {key: value[0] for key, value in obs([1.5]).items()}  # step 1 ends an episode
    branch_events = np.array([[0, 0, 0, 0], [1, 0, 0, 0]], np.float32)
    branch = Branch(3, 0, obs([10, 11]), np.full((2, 3), 7.0, np.float32), branch_events)
    rollout = Rollout(
        main, actions, np.zeros((4, 1)), np.zeros((4, 1), bool), np.zeros((4, 1), bool),
        events, final_obs={(1, 0): final}, branches=[branch],
    )  # fmt: skip
    buffer = ReplayBuffer(20, shape)
    next_id = add_rollout(buffer, rollout, np.array([0]), 1, warmup=False, history=3)
    assert next_id == 3 and len(buffer) == 4 + 3 + 2  # branch, episode 0 with its end, then 2
    n = len(buffer)
    stored, ego, into = buffer.episode[:n], buffer.ego[:n, 0], buffer.events[:n]
    # History 3 reaches back to frame 1, but the episode ending there is left out.
    np.testing.assert_array_equal(ego[stored == 1], [2, 3, 10, 11])
    np.testing.assert_array_equal(buffer.actions[:n][stored == 1, 0], [2, 7, 7, 0])
    np.testing.assert_array_equal(into[stored == 1], [[0, 0, 0, 0], [0, 1, 0, 0], *branch_events])
    np.testing.assert_array_equal(ego[stored == 0], [0, 1, 1.5])
    np.testing.assert_array_equal(ego[stored == 2], [2, 3])
    windows = buffer.sample(50, 3, np.random.default_rng(0), padded_history=2)
    markers = windows["ego"][..., 0].numpy()
    crossing = (markers >= 10).any(axis=1) & np.isin(markers, [0, 1, 1.5]).any(axis=1)
    assert not crossing.any() and (markers >= 10).any()
    # Holding out the second episode of the env holds out the branch from it too.
    held = ReplayBuffer(20, shape)
    add_rollout(held, rollout, np.array([0]), 1, False, 3, held_out=lambda env, k: k == 1)
    np.testing.assert_array_equal(held.episode[:n][held.held_out[:n]], [1, 1, 1, 1, 2, 2])


def _assert_same(loaded: ReplayBuffer, buffer: ReplayBuffer) -> None:
    assert (len(loaded), loaded.capacity) == (len(buffer), buffer.capacity)
    for key in ReplayBuffer._ARRAYS:
        np.testing.assert_array_equal(getattr(loaded, key), getattr(buffer, key))
    np.testing.assert_array_equal(loaded.valid_starts(6), buffer.valid_starts(6))


def test_a_saved_buffer_loads_as_it_was_and_its_empty_slots_take_no_room(tmp_path) -> None:
    buffer = ReplayBuffer(capacity=400)
    buffer.add(3, frames(3, 0, 12))
    buffer.add(4, frames(4, 0, 9), warmup=True)
    buffer.add(3, frames(3, 12, 5))
    path = tmp_path / "buffer.npz"
    buffer.save(path)
    loaded = ReplayBuffer.load(path)
    _assert_same(loaded, buffer)
    loaded.add(3, frames(3, 17, 2))  # it goes on where the saved one stopped
    check_windows(loaded, length=6)
    raw = sum(getattr(buffer, key).nbytes for key in ReplayBuffer._ARRAYS)
    assert path.stat().st_size < raw / 20  # 26 of 400 slots filled, constant rasters


def test_a_saved_buffer_that_wrapped_round_loads_as_it_was(tmp_path) -> None:
    buffer = ReplayBuffer(capacity=30)
    for episode_id in range(4):
        buffer.add(episode_id, frames(episode_id, 0, 11))  # 44 frames: the oldest 14 are gone
    path = tmp_path / "buffer.npz"
    buffer.save(path)
    loaded = ReplayBuffer.load(path)
    _assert_same(loaded, buffer)
    loaded.add(4, frames(4, 0, 7))
    buffer.add(4, frames(4, 0, 7))
    _assert_same(loaded, buffer)


def test_a_buffer_saved_with_every_slot_still_loads(tmp_path) -> None:
    """The format before saves kept only the filled slots (``save_every_slot``, the buffer
    benchmark's reference): every slot, ``meta`` = (next, size)."""
    buffer = ReplayBuffer(capacity=50)
    buffer.add(1, frames(1, 0, 8))
    buffer.add(2, frames(2, 0, 6), warmup=True)
    path = tmp_path / "old.npz"
    save_every_slot(buffer, path)
    _assert_same(ReplayBuffer.load(path), buffer)


def test_held_out_episodes_are_sampled_only_for_validation(tmp_path) -> None:
    buffer = ReplayBuffer(capacity=200)
    for episode_id in range(12):
        buffer.add(episode_id, frames(episode_id, 0, 9), held_out=episode_id % 3 == 0)
    rng = np.random.default_rng(0)
    trained = buffer.sample(300, 6, rng, padded_history=3)["ego"][..., 0].numpy()
    scored = buffer.sample(300, 6, rng, padded_history=3, held_out=True)["ego"][..., 0].numpy()
    assert set(np.unique(trained)) == {1, 2, 4, 5, 7, 8, 10, 11}
    assert set(np.unique(scored)) == {0, 3, 6, 9}
    assert buffer.window_count(6, 3) + buffer.window_count(6, 3, held_out=True) == 12 * 8
    buffer.save(tmp_path / "buffer.npz")
    loaded = ReplayBuffer.load(tmp_path / "buffer.npz")
    np.testing.assert_array_equal(loaded.held_out, buffer.held_out)
    only_held_out = ReplayBuffer(capacity=20)
    only_held_out.add(0, frames(0, 0, 9), held_out=True)
    with pytest.raises(ValueError, match="no window of 6 frames in the buffer's training"):
        only_held_out.sample(2, 6, rng)


def test_a_buffer_saved_before_episodes_could_be_held_out_holds_none_out(tmp_path) -> None:
    buffer = ReplayBuffer(capacity=50)
    buffer.add(0, frames(0, 0, 9))
    arrays = {k: getattr(buffer, k) for k in ReplayBuffer._ARRAYS if k != "held_out"}
    np.savez(tmp_path / "old.npz", meta=np.array([9, 9, 50]), last=buffer.last_steps(), **arrays)
    loaded = ReplayBuffer.load(tmp_path / "old.npz")
    assert not loaded.held_out.any() and loaded.window_count(6) == buffer.window_count(6) == 4


def test_episodes_are_held_out_at_the_share_asked_for_and_again_on_a_rerun() -> None:
    from rawmpc_lit.lit.interaction_data import held_out_episodes

    pairs = [(env, k) for env in range(4) for k in range(500)]
    draws = np.array([held_out_episodes(0.2, 7, 30)(env, k) for env, k in pairs])
    # 2000 episodes: a standard error of 0.009 on the share; 4 of them either side.
    assert abs(draws.mean() - 0.2) < 4 * np.sqrt(0.2 * 0.8 / len(pairs))
    assert (draws == [held_out_episodes(0.2, 7, 30)(env, k) for env, k in pairs]).all()
    other = np.array([held_out_episodes(0.2, 7, 31)(env, k) for env, k in pairs])
    assert (draws != other).any()  # another collection, other episodes
    assert not any(held_out_episodes(0.0, 7, 30)(env, k) for env, k in pairs)
