"""Shared helpers of the tests (real episodes, presets, a small buffer and world model, killing or
terminating a run midway)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from highway_env.vehicle.behavior import IDMVehicle
from omegaconf import OmegaConf

from rawmpc_lit import env_configs
from rawmpc_lit.env import make_env
from rawmpc_lit.env.driving import DEFAULT_EVENT_WEIGHTS
from rawmpc_lit.env.raster import DEFAULT_SENSOR
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.windows import drive_episode, episode_windows
from rawmpc_lit.models.config import scale_preset as preset
from rawmpc_lit.models.world_model import WorldModel
from rawmpc_lit.paths import CONFIG_DIR

SCALES = ("smoke", "laptop", "paper")
BEV_SHAPE = DEFAULT_SENSOR.shape
"""``(C, H, W)`` of a scenario's BEV frame by default (its velocity channels included)."""


def straight_path(
    forward_step: float, right_step: float, steps: int = 6
) -> tuple[torch.Tensor, torch.Tensor]:
    """Predicted poses of straight steps from the origin: displacements ``(1, 1, H, 2)``
    (``forward_step``, ``right_step`` metres a step) and zero heading changes ``(1, 1, H)``."""
    k = torch.arange(1, steps + 1, dtype=torch.float32)
    displacement = torch.stack([forward_step * k, right_step * k], dim=-1)[None, None]
    return displacement, torch.zeros(1, 1, steps)


def crash_env(gap: float = 25.0, lead_speed: float = 10.0):
    """Highway, no traffic but one slow car ``gap`` metres ahead in the ego's lane."""
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 0, "expert_in_info": True})
    env.reset(seed=0)
    u = env.unwrapped
    lane = u.vehicle.lane
    lon, _ = lane.local_coordinates(u.vehicle.position)
    lead = IDMVehicle(u.road, lane.position(lon + gap, 0.0), lane.heading_at(lon), speed=lead_speed)
    lead.target_speed = lead_speed
    u.road.vehicles.append(lead)
    return env


def crash_windows(history: int = 5, horizon: int = 3) -> dict[str, torch.Tensor]:
    """Windows of a real episode that ends in a rear-end collision (events are not all zero)."""
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 6, "expert_in_info": True})
    rng = np.random.default_rng(0)

    def policy(obs, info):
        if info["time"] < 2.0:
            return info["expert_action"] + np.array([rng.normal(0, 0.05), 0.0, 0.0], np.float32)
        return np.array([0.0, 1.0, 0.0], np.float32)  # full throttle into the traffic ahead

    for seed in range(20):
        episode = drive_episode(env, policy, 30, seed)
        if episode["events"][:, 0].any() and len(episode["bev"]) >= history + horizon:
            windows = episode_windows(episode, history, horizon)
            return {k: (v if k in ("seg", "mask") else v.float()) for k, v in windows.items()}
    raise RuntimeError("no seed crashed; the helper's policy no longer provokes a collision")


def kill_when(process: subprocess.Popen, ready: Callable[[], bool], timeout: float) -> None:
    """SIGKILL ``process``'s group (it was started with ``start_new_session``) as soon as
    ``ready()`` holds; fail if that does not happen within ``timeout`` seconds or the process ends
    first. The process is reaped either way."""
    try:
        deadline = time.time() + timeout
        while time.time() < deadline:
            if ready():
                return
            if process.poll() is not None:
                pytest.fail(f"the process ended (rc {process.returncode}) before it was killed")
            time.sleep(0.2)
        pytest.fail(f"not ready to be killed within {timeout} s")
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


PROC = Path("/proc/self/stat")
"""Where the process helpers below read from (Linux)."""


def _stat(pid: int | str) -> list[str]:
    """The fields of /proc/<pid>/stat after the command name: state, parent, ..."""
    return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie, ended but not reaped, does not)."""
    try:
        return _stat(pid)[0] != "Z"
    except OSError:
        return False


def children(pid: int) -> set[int]:
    """The live processes whose parent is ``pid``."""
    found = set()
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            state, parent = _stat(entry.name)[:2]
        except OSError:  # ended meanwhile
            continue
        if int(parent) == pid and state != "Z":
            found.add(int(entry.name))
    return found


def survivors_of_sigterm(
    process: subprocess.Popen, workers: Callable[[], set[int]], least: int, timeout: float = 120
) -> tuple[int, list[int]]:
    """Once ``workers()`` names ``least`` processes, SIGTERM ``process`` alone (as ``kill <pid>``
    does); return its exit status and those of the workers still alive 20 s after it ended.
    ``process`` was started with ``start_new_session``: what is left of its group is SIGKILLed
    once they are counted."""
    try:
        deadline = time.time() + timeout
        while len(found := workers()) < least:
            if process.poll() is not None or time.time() > deadline:
                pytest.fail(f"{least} workers did not start (rc {process.returncode})")
            time.sleep(0.5)
        time.sleep(5)  # into their work
        os.kill(process.pid, signal.SIGTERM)
        process.wait(timeout=60)
        deadline = time.time() + 20
        while any(alive(pid) for pid in found) and time.time() < deadline:
            time.sleep(0.5)
        return process.returncode, [pid for pid in found if alive(pid)]
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(process.pid, signal.SIGKILL)
        process.wait()


def edit_env_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch, scenario: str, **config) -> None:
    """Set ``config`` values in ``conf/env/<scenario>.yaml`` of a copy of the configs (made once
    under ``tmp_path``) that the scenario lookups by name (``env_configs``) read from then on."""
    conf = tmp_path / "conf"
    if not conf.exists():
        shutil.copytree(CONFIG_DIR, conf)
    path = conf / "env" / f"{scenario}.yaml"
    node = OmegaConf.load(path)
    for key, value in config.items():
        node.config[key] = value
    OmegaConf.save(node, path)
    monkeypatch.setattr(env_configs, "CONFIG_DIR", conf)


WEIGHTS = DEFAULT_EVENT_WEIGHTS
"""Eq. 6's event weights λ by default."""


def world_model() -> WorldModel:
    """A smoke-scale world model, seeded, in eval mode."""
    torch.manual_seed(0)
    return WorldModel(preset("smoke")).eval()


def buffer(episodes: int = 3, length: int = 12) -> ReplayBuffer:
    """Episodes whose executed action at step ``t`` of episode ``e`` is ``(0, t/20, e/10)``; the
    first one is a warm-up clip."""
    rng = np.random.default_rng(0)
    out = ReplayBuffer(capacity=100)
    for e in range(episodes):
        steps = np.arange(length)
        actions = np.stack([np.zeros(length), steps / 20, np.full(length, e / 10)], axis=1)
        out.add(
            e,
            {
                "bev": rng.random((length, *BEV_SHAPE)).astype(np.float32),
                "seg": np.zeros((length, 64, 64), dtype=np.uint8),
                "ego": rng.normal(size=(length, 7)).astype(np.float32),
                "events": np.zeros((length, 4), dtype=np.float32),
                "actions": actions.astype(np.float32),
            },
            warmup=e == 0,
        )
    return out


def fake_metric_runs(
    values: dict[str, list[list[float]]], metric: str
) -> dict[str, dict[int, pd.DataFrame]]:
    """Row -> seed -> a run whose routes have the given values of ``metric``."""
    runs: dict[str, dict[int, pd.DataFrame]] = {}
    for row, seeds in values.items():
        for seed, scores in enumerate(seeds):
            runs.setdefault(row, {})[seed] = pd.DataFrame(
                {
                    "scenario": "highway",
                    "route_seed": range(len(scores)),
                    "metric": metric,
                    "value": scores,
                }
            )
    return runs
