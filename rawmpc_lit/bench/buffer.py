"""Replay-buffer benchmark: the world-model stage saves its buffer after every collection.

A buffer of a laptop run's shape (``train.capacity`` = 10 000 slots, ``train.budget`` = 3000 frames
filled) holds real frames: the IDM/MOBIL expert drives a few highway episodes, and their frames are
repeated until the budget is filled (a frame's raster, 57 KB, is longer than deflate's 32 KB
window, so a repeat compresses no better than a new frame would). ``ReplayBuffer.save`` /
``load`` are timed against the format before it, every slot deflated at zlib's default level
(``np.savez_compressed``), in the same process with the two interleaved round by round; each
figure is the median over rounds.
"""

from __future__ import annotations

import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from rawmpc_lit.env import make_env
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.windows import as_frames, drive_episode

UNITS = {
    "frames": "filled slots",
    "capacity": "slots",
    "save_s": "s (median)",
    "reference_save_s": "s (median; every slot, zlib level 6)",
    "save_speedup": "x (target >= 3)",
    "load_s": "s (median)",
    "reference_load_s": "s (median)",
    "load_speedup": "x",
    "size_mb": "MB on disk",
    "reference_size_mb": "MB on disk",
}


def laptop_buffer(frames: int, capacity: int, episodes: int = 3) -> ReplayBuffer:
    """``frames`` slots of a ``capacity``-slot buffer filled with the expert's highway frames."""
    env = make_env("rawmpc/highway-v0", {"expert_in_info": True})
    driven = [
        as_frames(drive_episode(env, lambda obs, info: info["expert_action"], 60, seed=seed))
        for seed in range(episodes)
    ]
    env.close()
    buffer = ReplayBuffer(capacity, driven[0]["bev"].shape[1:])
    episode_id = 0
    while len(buffer) < frames:
        episode = driven[episode_id % len(driven)]
        count = min(len(episode["actions"]), frames - len(buffer))
        buffer.add(episode_id, {key: values[:count] for key, values in episode.items()})
        episode_id += 1
    return buffer


def save_every_slot(buffer: ReplayBuffer, path: Path) -> None:
    """The format before: every slot, ``np.savez_compressed`` (zlib's default level)."""
    np.savez_compressed(
        path,
        meta=np.array([buffer._next, len(buffer)]),
        last=buffer.last_steps(),
        **{key: getattr(buffer, key) for key in ReplayBuffer._ARRAYS},
    )


def timed(fn) -> float:
    start = time.perf_counter()
    fn()
    return time.perf_counter() - start


def run(quick: bool = False) -> dict[str, Any]:
    frames, capacity, rounds = (600, 2000, 2) if quick else (3000, 10_000, 5)
    buffer = laptop_buffer(frames, capacity)
    times: dict[str, list[float]] = {k: [] for k in ("save", "ref_save", "load", "ref_load")}
    with tempfile.TemporaryDirectory() as tmp:
        ours, reference = Path(tmp) / "buffer.npz", Path(tmp) / "reference.npz"
        for _ in range(rounds):
            times["save"].append(timed(lambda: buffer.save(ours)))
            times["ref_save"].append(timed(lambda: save_every_slot(buffer, reference)))
            times["load"].append(timed(lambda: ReplayBuffer.load(ours)))
            times["ref_load"].append(timed(lambda: ReplayBuffer.load(reference)))
        sizes = ours.stat().st_size / 1e6, reference.stat().st_size / 1e6
    median = {key: statistics.median(values) for key, values in times.items()}
    return {
        "frames": len(buffer),
        "capacity": buffer.capacity,
        "save_s": median["save"],
        "reference_save_s": median["ref_save"],
        "save_speedup": median["ref_save"] / median["save"],
        "load_s": median["load"],
        "reference_load_s": median["ref_load"],
        "load_speedup": median["ref_load"] / median["load"],
        "size_mb": sizes[0],
        "reference_size_mb": sizes[1],
    }
