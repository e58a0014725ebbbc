"""``python -m rawmpc_lit.train`` end to end at ``scale=smoke``; a killed run resumes."""

from __future__ import annotations

import json
import math
import os
import runpy
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import torch
from helpers import edit_env_file, kill_when
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from rawmpc_lit.agents.loading import random_candidate_agent, rawmpc_agent
from rawmpc_lit.agents.rawmpc import STOP_ACTION
from rawmpc_lit.env import make_env
from rawmpc_lit.env.raster import OBSTACLE, RasterSpec
from rawmpc_lit.env_configs import extra_scenarios
from rawmpc_lit.eval import selection
from rawmpc_lit.lit.replay import ReplayBuffer
from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.paths import CONFIG_DIR, PROJECT_ROOT
from rawmpc_lit.planning.checked import CheckedPredictor
from rawmpc_lit.planning.ego_kinematics import EgoKinematics
from rawmpc_lit.planning.map_check import StaticMapCheck
from rawmpc_lit.planning.vehicle_check import VehicleCheck
from rawmpc_lit.stages.labels import collection_kinematics
from rawmpc_lit.stages.world_model import data_module, world_model_module
from rawmpc_lit.train import run, set_threads, stage_dirs


def smoke_cfg(run_dir: Path, *overrides: str):
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose(
            config_name="train",
            overrides=["scale=smoke", f"run_dir={run_dir}", "train.workers=1", *overrides],
        )


def drive(agent, steps: int = 6) -> list[np.ndarray]:
    env = make_env("rawmpc/highway-v0", {"vehicles_count": 4})
    obs, info = env.reset(seed=0)
    actions = []
    for _ in range(steps):
        action = agent.act(obs, info)
        assert action.shape == (3,) and np.isfinite(action).all()
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        if terminated or truncated:
            break
    return actions


@pytest.mark.slow
def test_smoke_training_leaves_checkpoints_that_load_and_drive(tmp_path) -> None:
    run_dir = run(smoke_cfg(tmp_path / "run"))
    for name in ("config.yaml", "world_model.ckpt", "proposer.ckpt", "buffer.npz", "summary.json"):
        assert (run_dir / name).exists(), name
    summary = json.loads((run_dir / "summary.json").read_text())
    assert summary["stages"]["world_model_stage"]["collected"] == {"warmup": 16, "online": 144}
    assert sum(summary["stages"]["world_model_stage"]["modes"].values()) > 0
    buffer = ReplayBuffer.load(run_dir / "buffer.npz")
    assert len(buffer) >= 160 and buffer.warmup.sum() >= 16
    assert (run_dir / "logs").exists()  # CSV training curves
    agent = rawmpc_agent(run_dir)
    assert len(drive(agent)) >= 3
    assert agent.last_plan is not None and agent.last_plan.candidates.shape[1:3] == (10, 3)
    assert len(drive(random_candidate_agent(run_dir))) >= 3
    mixed = rawmpc_agent(run_dir, random_candidates=4)  # 4 random smooth ones after the 10
    assert len(drive(mixed)) >= 3 and mixed.last_plan.candidates.shape[1] == 14
    assert len(drive(rawmpc_agent(run_dir, proposal_temperature=3.0))) >= 3
    for stopping in (
        rawmpc_agent(run_dir, stop_candidate=True),
        random_candidate_agent(run_dir, stop_candidate=True),
    ):
        assert len(drive(stopping)) >= 3 and stopping.last_plan.candidates.shape[1] == 11
        assert (stopping.last_plan.candidates[0, -1] == torch.tensor(STOP_ACTION)).all()
    alone = {"action_selection": False}  # the proposer alone executes its first proposal
    np.testing.assert_array_equal(
        np.stack(drive(rawmpc_agent(run_dir, **alone))),
        np.stack(drive(rawmpc_agent(run_dir, **alone, stop_candidate=True))),
    )
    checked = rawmpc_agent(run_dir, map_check=True, vehicle_check=True)
    static, vehicles = checked.controller.predictor.checks
    assert isinstance(static, StaticMapCheck) and isinstance(vehicles, VehicleCheck)
    sensor = RasterSpec.from_config(OmegaConf.load(run_dir / "config.yaml").env.config.observation)
    assert static.spec == vehicles.spec == sensor and vehicles.step_seconds == 0.5  # 2 Hz
    assert len(drive(checked)) >= 3
    checked_random = random_candidate_agent(run_dir, vehicle_check=True)
    assert [type(c) for c in checked_random.controller.predictor.checks] == [VehicleCheck]
    assert not isinstance(agent.controller.predictor, CheckedPredictor)  # the paper's default
    assert rawmpc_agent(run_dir, kinematic_ego=True).controller.predictor.kinematic_ego
    ended = rawmpc_agent(run_dir, terminal_events=["collision_static"])
    assert ended.controller.terminal_events == ("collision_static",)
    assert agent.controller.terminal_events == ()  # the paper's default
    counts = WorldModelModule.load_from_checkpoint(run_dir / "world_model.ckpt")
    calibrated = rawmpc_agent(run_dir, calibrated_events=True).controller.predictor.model
    torch.testing.assert_close(calibrated.event_logit_shift, -counts.event_pos_weight().log())
    assert not agent.controller.predictor.model.event_logit_shift.any()  # the paper's default
    with pytest.raises(ValueError, match="random_candidates must be >= 0"):
        rawmpc_agent(run_dir, random_candidates=-1)
    # A run from before our planner options (its config.yaml lacks them) plans as the paper's.
    config = OmegaConf.load(run_dir / "config.yaml")
    for option in (
        "map_check",
        "vehicle_check",
        "kinematic_ego",
        "terminal_events",
        "calibrated_events",
        "random_candidates",
        "proposal_temperature",
        "stop_candidate",
    ):
        del config.planner[option]
    OmegaConf.save(config, run_dir / "config.yaml")
    old = rawmpc_agent(run_dir)
    assert old.controller.terminal_events == () and old.last_plan is None
    assert not isinstance(old.controller.predictor, CheckedPredictor)
    assert len(drive(old)) >= 3 and old.last_plan.candidates.shape[1] == 10
    # The selection check reads a trained run: steps 0 and 2 of one route, as JSON.
    out = tmp_path / "selection.json"
    selection.main(["--run", str(run_dir), "--routes", "1", "--max-steps", "4", "--out", str(out)])
    checked = json.loads(out.read_text())
    assert checked["runs"][str(run_dir)]["both"]["states"] == 2
    assert checked["over_runs"]["proposals"]["states"][1] is None  # one run: no interval
    assert selection.OTHER not in checked["runs"][str(run_dir)]
    # Another training's proposer in the same states: given the run's own, probed at every step
    # (its generator then draws as the agent's does), it is the agent's own proposals again.
    argv = ["--run", str(run_dir), "--routes", "1", "--max-steps", "3", "--every", "1"]
    selection.main([*argv, "--proposer-of", str(run_dir), "--out", str(out)])
    probed = json.loads(out.read_text())["runs"][str(run_dir)]
    assert probed[selection.OTHER]["states"] == 3
    assert probed[selection.OTHER] == probed["proposals"]


@pytest.mark.slow
def test_a_killed_run_resumes_from_its_checkpoint(tmp_path) -> None:
    run_dir = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "rawmpc_lit.train",
        "scale=smoke",
        f"run_dir={run_dir}",
        "train.workers=1",
        "train.epochs=4",
        "train.budget=400",
        "train.steps_per_epoch=20",
    ]
    env = {**os.environ, "WANDB_MODE": "disabled"}
    process = subprocess.Popen(
        cmd,
        cwd=PROJECT_ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    cache = Path(env["RAWMPC_CACHE"]) / "world_model_stage"
    kill_when(process, lambda: bool(list(cache.glob("*/checkpoints/last.ckpt"))), timeout=240)
    assert not list(cache.glob("*/world_model.ckpt"))  # killed mid-training

    finished = subprocess.run(
        cmd, cwd=PROJECT_ROOT, env=env, capture_output=True, text=True, timeout=600
    )
    assert finished.returncode == 0, finished.stderr[-2000:]
    assert "resuming from" in finished.stderr + finished.stdout
    summary = json.loads((run_dir / "summary.json").read_text())
    # The bare command's stages are those a sweep (which imports the module) trains.
    in_process = stage_dirs(smoke_cfg(run_dir, *cmd[6:]))
    assert summary["dirs"] == {name: str(d) for name, _, d in in_process}
    # The budget is spent exactly once: 10% warm-up, and four online shares, none repeated.
    assert summary["stages"]["world_model_stage"]["collected"] == {"warmup": 40, "online": 360}
    assert (run_dir / "proposer.ckpt").exists()


def test_event_balance_is_a_training_switch(tmp_path) -> None:
    balanced = world_model_module(smoke_cfg(tmp_path / "run"))  # the default
    assert balanced.hparams.event_balance and balanced.hparams.max_event_pos_weight == 100
    assert balanced.event_pos_weight().tolist() == [1.0] * 4  # nothing counted yet
    capped = world_model_module(smoke_cfg(tmp_path / "run", "train.max_event_pos_weight=7"))
    assert capped.hparams.max_event_pos_weight == 7
    plain = world_model_module(smoke_cfg(tmp_path / "run", "train.event_balance=false"))
    assert not plain.hparams.event_balance and plain.event_pos_weight() is None  # the paper's BCE


def test_threads_limit_torch_and_null_leaves_its_default(tmp_path) -> None:
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        set_threads(smoke_cfg(tmp_path / "run"))  # the default: null
        assert torch.get_num_threads() == 2
        set_threads(smoke_cfg(tmp_path / "run", "threads=1"))
        assert torch.get_num_threads() == 1
        with pytest.raises(ValueError, match="threads must be >= 1"):
            set_threads(smoke_cfg(tmp_path / "run", "threads=0"))
    finally:
        torch.set_num_threads(before)


@pytest.mark.parametrize("seed", ["abc", "1.5", "true"])
def test_a_seed_that_is_not_an_integer_is_refused_before_any_stage(tmp_path, seed: str) -> None:
    with pytest.raises(ValueError, match=f"(?i)seed must be an integer, got .*{seed}"):
        run(smoke_cfg(tmp_path / "run", f"seed={seed}"))
    assert not (tmp_path / "run").exists()


def test_the_world_model_reads_as_many_channels_as_the_env_draws(tmp_path) -> None:
    assert world_model_module(smoke_cfg(tmp_path / "run")).model.cfg.bev_channels == 7
    plain = smoke_cfg(tmp_path / "run", "env.config.observation.velocity_channels=false")
    assert world_model_module(plain).model.cfg.bev_channels == 5
    with pytest.raises(ValueError, match="disagrees with the env's raster"):
        world_model_module(smoke_cfg(tmp_path / "run", "+model.bev_channels=5"))


def test_stage_cache_keys_follow_what_each_stage_depends_on(tmp_path) -> None:
    def dirs(*overrides: str) -> dict[str, Path]:
        return {name: d for name, _, d in stage_dirs(smoke_cfg(tmp_path / "run", *overrides))}

    base = dirs()
    threads = torch.get_num_threads()
    try:  # a sum over another number of threads adds in another order: other weights
        torch.set_num_threads(threads + 1)
        more_threads = dirs()
    finally:
        torch.set_num_threads(threads)
    assert all(more_threads[name] != base[name] for name in base)
    assert dirs() == base
    assert dirs("planner.action_selection=false") == base  # evaluation-only: shares training
    assert dirs("train.workers=2") == base  # how fast the envs step, not what they collect
    assert dirs("train.envs=4")["world_model_stage"] != base["world_model_stage"]
    ppo = dirs("agent=ppo")
    assert dirs("agent=ppo", "train.workers=2") == ppo
    assert dirs("agent=ppo", "train.envs=1") != ppo
    assert dirs("agent=ppo", "trainer.log_every_n_steps=1") == ppo  # it reads where torch runs
    assert dirs("agent=ppo", "trainer=gpu") != ppo
    relogged = dirs("trainer.log_every_n_steps=1")  # the world model's trainer reads all of it,
    assert relogged["world_model_stage"] != base["world_model_stage"]  # and the rest follow it
    supervision = dirs("proposer.supervision=expert")
    assert supervision["world_model_stage"] == base["world_model_stage"]
    assert supervision["labels_stage"] != base["labels_stage"]
    assert supervision["proposer_stage"] != base["proposer_stage"]
    for fit in ("positives=2", "negatives=3", "reconstruction=sum", "steer_scale=0.05", "steps=9"):
        refit = dirs(f"proposer.{fit}")  # the fit's settings: the same labels, another fit
        assert refit["labels_stage"] == base["labels_stage"], fit
        assert refit["proposer_stage"] != base["proposer_stage"], fit
    more = dirs("proposer.states=16")
    assert more["labels_stage"] != base["labels_stage"]
    assert dirs("proposer.num_samples=20")["labels_stage"] != base["labels_stage"]
    checked = dirs("planner.map_check=true")  # the proposer's labels follow the planner's cost
    assert checked["world_model_stage"] == base["world_model_stage"]
    assert checked["labels_stage"] != base["labels_stage"]
    assert checked["proposer_stage"] != base["proposer_stage"]
    traffic = dirs("planner.vehicle_check=true")
    assert traffic["world_model_stage"] == base["world_model_stage"]
    assert traffic["labels_stage"] not in (base["labels_stage"], checked["labels_stage"])
    kinematic = dirs("planner.kinematic_ego=true")
    assert kinematic["world_model_stage"] == base["world_model_stage"]
    assert kinematic["labels_stage"] != base["labels_stage"]
    assert kinematic["proposer_stage"] != base["proposer_stage"]
    ended = dirs("planner.terminal_events=[collision_vehicle,collision_static]")
    assert ended["world_model_stage"] != base["world_model_stage"]  # the interaction ranks with it
    assert ended["labels_stage"] != base["labels_stage"]
    calibrated = dirs("planner.calibrated_events=true")
    assert calibrated["world_model_stage"] != base["world_model_stage"]  # the interaction too
    assert calibrated["labels_stage"] != base["labels_stage"]
    horizon = dirs("planner.horizon=5")  # the world model trains on H-step windows
    assert horizon["world_model_stage"] != base["world_model_stage"]
    assert dirs("agent=mbrl")["world_model_stage"] == base["world_model_stage"]
    assert dirs("agent=rawmpc_nowarmup")["world_model_stage"] != base["world_model_stage"]
    assert dirs("seed=1")["world_model_stage"] != base["world_model_stage"]
    assert dirs("train.event_balance=false")["world_model_stage"] != base["world_model_stage"]
    held_out = dirs("train.val_share=0.1")  # fewer episodes train the world model
    assert held_out["world_model_stage"] != base["world_model_stage"]
    plain_raster = dirs("env.config.observation.velocity_channels=false")
    assert plain_raster["world_model_stage"] != base["world_model_stage"]
    mixed = dirs("train.extra_scenarios=[construction_zone]")
    assert mixed["world_model_stage"] != base["world_model_stage"]


def test_kinematic_labels_take_the_one_kinematics_the_buffer_was_collected_with(
    tmp_path, monkeypatch
) -> None:
    both = smoke_cfg(tmp_path, "train.extra_scenarios=[construction_zone]")
    expected = EgoKinematics(3.0, 8.0, np.pi / 4, 1.0, frame_seconds=0.1, frames_per_step=5)
    assert collection_kinematics(both) == expected
    with pytest.raises(ValueError, match="several"):  # a dry and a wet road: two frictions
        collection_kinematics(smoke_cfg(tmp_path, "env.weather=[sunny,rainy]"))
    edit_env_file(tmp_path, monkeypatch, "construction_zone", action={"max_braking": 6.0})
    with pytest.raises(ValueError, match="construction-zone"):
        collection_kinematics(both)


def test_an_edit_of_an_extra_scenarios_env_file_retrains_the_stages_that_mix_it_in(
    tmp_path, monkeypatch
) -> None:
    def dirs(*overrides: str) -> dict[str, Path]:
        return {name: d for name, _, d in stage_dirs(smoke_cfg(tmp_path / "run", *overrides))}

    mixed = "train.extra_scenarios=[construction_zone]"
    base, alone, ppo = dirs(mixed), dirs(), dirs(mixed, "agent=ppo")  # ppo reads the key alone
    edit_env_file(tmp_path, monkeypatch, "construction_zone", zone_length=20.0)
    edited = dirs(mixed)
    assert edited["world_model_stage"] != base["world_model_stage"]
    assert edited["labels_stage"] != base["labels_stage"]  # they follow the world model
    assert edited["proposer_stage"] != base["proposer_stage"]
    assert dirs(mixed, "agent=ppo") != ppo
    assert dirs() == alone  # a run without the extra scenario does not read the file


@pytest.mark.filterwarnings("ignore:'rawmpc_lit.train' found in sys.modules:RuntimeWarning")
def test_stage_keys_do_not_depend_on_the_name_the_training_module_runs_under(tmp_path) -> None:
    """``python -m rawmpc_lit.train`` runs the module as ``__main__``; a sweep imports it."""
    as_script = runpy.run_module("rawmpc_lit.train", run_name="rawmpc_lit_train_as_a_script")
    cfg = smoke_cfg(tmp_path / "run")
    assert as_script["__name__"] != "rawmpc_lit.train"
    assert as_script["stage_dirs"](cfg) == stage_dirs(cfg)


def test_a_change_of_a_stages_code_retrains_it_and_the_stages_after_it(
    tmp_path, monkeypatch
) -> None:
    from rawmpc_lit import train

    def dirs() -> dict[str, Path]:
        return {name: d for name, _, d in train.stage_dirs(smoke_cfg(tmp_path / "run"))}

    real = train.code_fingerprint

    def edit(module: str) -> dict[str, Path]:
        """The stage keys once ``module``'s code has changed."""
        monkeypatch.setattr(
            train,
            "code_fingerprint",
            lambda modules: real(modules) + (f"+an edit of {module}" if module in modules else ""),
        )
        return dirs()

    base = dirs()
    edited = edit("rawmpc_lit.train")  # read by every stage
    assert all(edited[stage] != base[stage] for stage in base), (edited, base)
    first = edit("rawmpc_lit.stages.world_model")  # the first stage: the others follow it
    assert all(first[stage] != base[stage] for stage in base), (first, base)
    middle = edit("rawmpc_lit.stages.labels")
    assert middle["world_model_stage"] == base["world_model_stage"]
    assert middle["labels_stage"] != base["labels_stage"]
    assert middle["proposer_stage"] != base["proposer_stage"]
    last = edit("rawmpc_lit.stages.proposer")
    assert last["world_model_stage"] == base["world_model_stage"]
    assert last["labels_stage"] == base["labels_stage"]
    assert last["proposer_stage"] != base["proposer_stage"]


def test_extra_scenarios_are_seen_through_the_envs_sensor_and_weather(tmp_path) -> None:
    assert extra_scenarios(smoke_cfg(tmp_path / "run")) == []  # the default: env's alone
    cfg = smoke_cfg(
        tmp_path / "run",
        "train.extra_scenarios=[construction_zone,merge]",
        "env.weather=rainy",
        "env.config.observation.rows=32",
    )
    (zone_id, zone), (merge_id, merge) = extra_scenarios(cfg)
    assert (zone_id, merge_id) == ("rawmpc/construction-zone-v0", "rawmpc/merge-v0")
    assert zone["zone_length"] == 40.0  # the scenario's own roads and traffic
    for config in (zone, merge):
        assert config["observation"] == dict(cfg.env.config.observation)
        assert config["weather"] == "rainy"
    with pytest.raises(ValueError, match="unknown scenario 'nowhere'"):
        extra_scenarios(smoke_cfg(tmp_path / "run", "train.extra_scenarios=[nowhere]"))


def test_the_warm_up_logs_clips_of_every_training_scenario(tmp_path) -> None:
    overrides = ("train.budget=120", "train.warmup_ratio=0.5")  # 30 steps in each of two envs
    highway_only = data_module(smoke_cfg(tmp_path / "run", *overrides))
    mixed = data_module(
        smoke_cfg(tmp_path / "run", *overrides, "train.extra_scenarios=[construction_zone]")
    )
    for data in (highway_only, mixed):
        data.show_progress = False
        data.warm_up()
        assert data.collected["warmup"] == 60 and len(data.buffer) >= 60
    # Only the construction zone's barriers light up the obstacle class.
    n = len(mixed.buffer)
    assert (mixed.buffer.seg[:n] == OBSTACLE).any(axis=(1, 2)).sum() > 0
    assert not (highway_only.buffer.seg[: len(highway_only.buffer)] == OBSTACLE).any()


@pytest.mark.slow
def test_agents_sharing_a_world_model_train_it_once(tmp_path) -> None:
    rawmpc_dir = run(smoke_cfg(tmp_path / "rawmpc"))
    trained = (rawmpc_dir / "world_model.ckpt").resolve()
    stamp = trained.stat().st_mtime_ns
    mbrl_dir = run(smoke_cfg(tmp_path / "mbrl", "agent=mbrl"))
    assert (mbrl_dir / "world_model.ckpt").resolve() == trained
    assert trained.stat().st_mtime_ns == stamp  # not trained again
    assert (mbrl_dir / "mbrl.ckpt").exists() and not (mbrl_dir / "proposer.ckpt").exists()


@pytest.mark.slow
def test_concurrent_runs_of_one_config_train_each_stage_once(tmp_path) -> None:
    """Two jobs of a sweep that share a stage take turns at it: one trains, the other waits and
    finds it in the cache."""
    env = {**os.environ, "RAWMPC_CACHE": str(tmp_path / "cache")}
    jobs = [
        subprocess.Popen(
            [
                sys.executable,
                "-m",
                "rawmpc_lit.train",
                "scale=smoke",
                "train.workers=1",
                f"run_dir={tmp_path / f'run{i}'}",
            ],
            cwd=PROJECT_ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for i in range(2)
    ]
    logs = [job.communicate(timeout=600)[0] for job in jobs]
    assert [job.returncode for job in jobs] == [0, 0], logs
    for stage in ("world_model_stage", "labels_stage", "proposer_stage"):
        trained = sum(log.count(f"stage {stage} in ") for log in logs)
        cached = sum(log.count(f"stage {stage}: cached") for log in logs)
        assert (trained, cached) == (1, 1), stage
    ckpts = {(tmp_path / f"run{i}" / "proposer.ckpt").resolve() for i in range(2)}
    assert len(ckpts) == 1


def test_counterfactual_branches_come_out_of_the_online_budget(tmp_path) -> None:
    from rawmpc_lit.stages.world_model import interaction_policy

    cfg = smoke_cfg(tmp_path / "run", "train.branch_rate=1.0")  # 144 online frames, 72 an epoch
    data, module = data_module(cfg), world_model_module(cfg)
    data.show_progress = False
    policy = interaction_policy(cfg, module)
    rollout = data.collect_online(policy)
    # Half of the epoch's frames drive the batch (18 steps of 2 envs); every segment start (every
    # H = 3 steps of an episode) branches, with probability 1.
    starts = sum(policy.mode_counts[m] for m in ("rand", "bad", "good"))
    assert rollout.num_steps == 36 and len(rollout.branches) == starts >= 12
    assert sum(policy.mode_counts[m] for m in ("branch_bad", "branch_good")) == starts
    assert starts <= rollout.branch_steps <= 3 * starts
    assert data.collected == {"warmup": 0, "online": 36 + rollout.branch_steps,
                              "branches": rollout.branch_steps}  # fmt: skip
    n = len(data.buffer)
    episode, step = data.buffer.episode[:n], data.buffer.step[:n]

    def stored_as_an_episode(branch) -> bool:  # its history, then the branch, and nothing else
        for slot in np.flatnonzero((data.buffer.ego[:n] == branch.obs["ego"][-1]).all(axis=1)):
            length = step[slot] + 1
            if (episode == episode[slot]).sum() == length and (
                len(branch.actions) + 1 <= length <= len(branch.actions) + cfg.model.history
            ):
                return True
        return False

    assert all(stored_as_an_episode(branch) for branch in rollout.branches)
    # The next epoch asks for what is left of the budget, at most an epoch's 72 frames; half of
    # them drive the batch (2 envs), and its branches count against the budget too.
    before = data.collected["online"]
    frames = min(72, data.online_budget - before)
    second = data.collect_online(policy)
    assert second.num_steps == 2 * math.ceil(frames / 2 / 2)
    assert data.collected["online"] == before + second.num_steps + second.branch_steps
    assert data.collected["online"] >= 0.75 * data.online_budget
    while data.collected["online"] < data.online_budget:  # what is left, then nothing more
        data.collect_online(policy)
    assert data.collect_online(policy) is None


def test_held_out_episodes_score_the_world_model_and_never_train_it(tmp_path) -> None:
    from rawmpc_lit.stages.world_model import train_world_model

    cfg = smoke_cfg(tmp_path / "run", "train.val_share=0.5", "train.val_batches=2")
    data = data_module(cfg)
    data.show_progress = False
    (tmp_path / "run").mkdir()
    train_world_model(cfg, tmp_path / "run", data)
    held_out = data.buffer.held_out[: len(data.buffer)]
    assert 0 < held_out.mean() < 1
    seen = data.train_dataloader().dataset
    slots = np.concatenate([batch["slot"].numpy().ravel() for batch in seen])
    assert not data.buffer.held_out[slots].any()
    (curves,) = (tmp_path / "run").rglob("metrics.csv")
    scored = pd.read_csv(curves)["val/loss_total"].dropna()
    assert len(scored) == cfg.train.epochs and np.isfinite(scored).all()  # after every epoch
    with pytest.raises(ValueError, match="val_share must be in"):
        data_module(smoke_cfg(tmp_path / "run", "train.val_share=1.0"))
