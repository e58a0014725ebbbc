"""WorldModelModule: fits with Lightning on the CPU, logs its metrics, checkpoints and reloads."""

from __future__ import annotations

import dataclasses

import lightning as L
import pytest
import torch
import torch.nn.functional as F
from helpers import crash_windows, preset
from hydra import compose, initialize_config_dir
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger
from torch.utils.data import DataLoader, StackDataset

from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.paths import CONFIG_DIR


def loader(windows: dict[str, torch.Tensor]) -> DataLoader:
    return DataLoader(StackDataset(**windows), batch_size=4)


def fit(
    module: WorldModelModule, windows: dict[str, torch.Tensor], tmp_path, **trainer_args
) -> tuple[L.Trainer, ModelCheckpoint]:
    """Fit ``module`` on ``windows`` (the same windows validate it) with CSV logs and a last
    checkpoint under ``tmp_path``."""
    checkpoint = ModelCheckpoint(dirpath=tmp_path / "ckpt", save_last=True)
    trainer = L.Trainer(
        accelerator="cpu",
        logger=CSVLogger(tmp_path),
        callbacks=[checkpoint],
        enable_progress_bar=False,
        enable_model_summary=False,
        **trainer_args,
    )
    trainer.fit(module, loader(windows), loader(windows))
    return trainer, checkpoint


def test_fit_logs_metrics_and_checkpoint_reloads(tmp_path) -> None:
    torch.manual_seed(0)
    windows = crash_windows()
    module = WorldModelModule(dataclasses.asdict(preset("smoke")), lr=1e-3, max_steps=4)
    # Every window validates: the collision, the one event, is in the episode's last ones.
    trainer, checkpoint = fit(module, windows, tmp_path, max_steps=4, val_check_interval=2)
    logged = trainer.callback_metrics
    for key in (
        "train/loss_total",
        "val/loss_world",
        "val/loss_seg_dice",
        "val/miou",
        "val/event_recall",
        "val/event_precision",
        "val/event_auroc",
        "val/ego_position_error_m",
    ):
        assert key in logged and torch.isfinite(logged[key]), key
    restored = WorldModelModule.load_from_checkpoint(checkpoint.last_model_path)
    for (name, a), b in zip(
        module.model.state_dict().items(), restored.model.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(a, b, msg=name)
    assert restored.model.cfg == module.model.cfg


def test_event_balance_counts_the_training_steps_and_checkpoints_them(tmp_path) -> None:
    torch.manual_seed(0)
    windows = crash_windows()
    module = WorldModelModule(dataclasses.asdict(preset("smoke")), max_steps=2, event_balance=True)
    # validation (sanity steps, then after each step) must count nothing
    trainer, checkpoint = fit(
        module, windows, tmp_path, max_steps=2, val_check_interval=1, num_sanity_val_steps=2
    )
    seen = [batch for batch, _ in zip(loader(windows), range(2), strict=False)]
    h = module.model.cfg.history
    valid = torch.cat([b["mask"][:, h:].flatten().bool() for b in seen])
    events = torch.cat([b["events"][:, h:].flatten(0, 1) for b in seen])[valid]
    positives = (events > 0.5).sum(0)
    assert positives.sum() > 0, "the crash windows' first batches hold no event"
    torch.testing.assert_close(module.event_positives, positives)
    assert module.event_steps.item() == valid.sum().item()
    expected = ((valid.sum() - positives) / positives.clamp(min=1)).clamp(1.0, 100.0)
    torch.testing.assert_close(module.event_pos_weight(), expected)
    assert "train/event_pos_weight_collision_vehicle" in trainer.callback_metrics
    restored = WorldModelModule.load_from_checkpoint(checkpoint.last_model_path)
    torch.testing.assert_close(restored.event_positives, module.event_positives)
    torch.testing.assert_close(restored.event_pos_weight(), module.event_pos_weight())


def test_a_checkpoint_without_event_counts_loads_with_none_counted(tmp_path) -> None:
    module = WorldModelModule(dataclasses.asdict(preset("smoke")), event_balance=True)
    trainer = L.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False)
    trainer.strategy.connect(module)
    trainer.save_checkpoint(tmp_path / "new.ckpt")
    checkpoint = torch.load(tmp_path / "new.ckpt", weights_only=False)
    for name in ("event_positives", "event_steps"):
        del checkpoint["state_dict"][name]
    torch.save(checkpoint, tmp_path / "old.ckpt")
    restored = WorldModelModule.load_from_checkpoint(tmp_path / "old.ckpt")
    assert restored.event_positives.tolist() == [0.0] * 4 and restored.event_steps.item() == 0
    for (name, a), b in zip(
        module.model.state_dict().items(), restored.model.state_dict().values(), strict=True
    ):
        torch.testing.assert_close(a, b, msg=name)


def test_a_checkpoint_from_before_the_model_switches_keeps_its_dynamics(tmp_path) -> None:
    units = {"steer_scale": 1.0, "ego_target_scales": (30.0, 50.0, 10.0, 1.0)}
    cfg = preset("smoke", residual_dynamics=False, **units)
    module = WorldModelModule(dataclasses.asdict(cfg))
    trainer = L.Trainer(accelerator="cpu", logger=False, enable_progress_bar=False)
    trainer.strategy.connect(module)
    trainer.save_checkpoint(tmp_path / "new.ckpt")
    checkpoint = torch.load(tmp_path / "new.ckpt", weights_only=False)
    for name in ("residual_dynamics", "decode_observed", "seg_class_balance", *units):
        del checkpoint["hyper_parameters"]["model"][name]
    torch.save(checkpoint, tmp_path / "old.ckpt")
    restored = WorldModelModule.load_from_checkpoint(tmp_path / "old.ckpt")
    cfg = restored.model.cfg
    assert not (cfg.residual_dynamics or cfg.decode_observed or cfg.seg_class_balance)
    assert (cfg.steer_scale, cfg.ego_target_scales) == tuple(units.values())
    assert restored.hparams.model["residual_dynamics"] is False
    assert restored.model.encoder.cfg is cfg and restored.model.event_decoder.cfg is cfg
    state = torch.randn(1, cfg.state_tokens, cfg.d_model)
    actions = torch.rand(1, 2, 3, 3)
    # The next state itself, from steer as it comes, as it was trained: the saved module's rollout.
    with torch.no_grad():
        torch.testing.assert_close(
            restored.model.rollout(None, state, actions), module.model.rollout(None, state, actions)
        )
        bev, ego = (
            torch.rand(1, cfg.history, cfg.bev_channels, 64, 64),
            torch.randn(1, cfg.history, 7),
        )
        inputs = (bev, ego, torch.rand(1, cfg.history - 1, 3), actions)
        old, new = restored.model.predict(*inputs), module.model.predict(*inputs)
        torch.testing.assert_close(old.displacement, new.displacement)  # in the units it had
    fresh = WorldModelModule.load_from_checkpoint(tmp_path / "new.ckpt")
    assert fresh.model.cfg == module.model.cfg  # a checkpoint that saved them keeps them


@pytest.mark.parametrize("positives", [1, 10, 60, 99])
def test_the_calibrated_head_reads_the_weighted_bce_minimiser_as_the_event_rate(
    positives: int,
) -> None:
    """Events seen on ``p = positives / 200`` of the steps: the module weighs their positives
    ``w = (1 - p) / p`` (``event_pos_weight``), a BCE so weighted is minimised by ``logit = log(w p
    / (1 - p)) = 0``, and the calibrated head's shift (``calibrate_events``) reads that logit as
    ``p`` again."""
    module = WorldModelModule(
        dataclasses.asdict(preset("smoke")), event_balance=True, max_event_pos_weight=1000.0
    )
    module.event_positives.fill_(positives)
    module.event_steps.fill_(200)
    p = positives / 200
    weight = module.event_pos_weight().double()
    torch.testing.assert_close(weight, torch.full_like(weight, (1 - p) / p))
    logit = torch.zeros_like(weight, requires_grad=True)
    loss = F.binary_cross_entropy_with_logits(logit, torch.full_like(logit, p), pos_weight=weight)
    (grad,) = torch.autograd.grad(loss, logit)
    assert grad.abs().max().item() < 1e-6  # 0 is the weighted BCE's minimiser (w is float32)
    shift = module.calibrate_events(True).event_logit_shift.double()
    torch.testing.assert_close(torch.sigmoid(logit.detach() + shift), torch.full_like(shift, p))
    assert not module.calibrate_events(False).event_logit_shift.any()  # off: the head as decoded


def test_calibrated_events_shift_the_predicted_logits_by_minus_log_the_weight() -> None:
    torch.manual_seed(0)
    module = WorldModelModule(dataclasses.asdict(preset("smoke")), event_balance=True)
    module.event_positives.copy_(torch.tensor([1, 0, 50, 4]))
    module.event_steps.fill_(201)
    weight = torch.tensor([100.0, 100.0, 151 / 50, 197 / 4])  # negatives over positives, <= 100
    torch.testing.assert_close(module.event_pos_weight(), weight)
    model = module.model.eval()
    h, horizon = model.cfg.history, 3
    size = model.cfg.raster_size
    bev = torch.rand(2, h, model.cfg.bev_channels, size, size)
    ego, past = torch.randn(2, h, 7), torch.randn(2, h - 1, 3)
    candidates = torch.rand(2, 4, horizon, 3)

    def event_logits(calibrated: bool) -> torch.Tensor:
        with torch.no_grad():
            events = module.calibrate_events(calibrated).predict(bev, ego, past, candidates).events
        return torch.logit(events.double())

    as_decoded = event_logits(False)
    torch.testing.assert_close(
        event_logits(True), as_decoded - weight.double().log(), atol=1e-4, rtol=1e-4
    )
    torch.testing.assert_close(event_logits(False), as_decoded)  # switched back off
    assert "event_logit_shift" not in model.state_dict()  # the weights do not carry it
    plain = WorldModelModule(dataclasses.asdict(preset("smoke")))  # plain BCE: nothing to undo
    assert not plain.calibrate_events(True).event_logit_shift.any()


def test_plain_bce_has_no_event_weight() -> None:
    module = WorldModelModule(dataclasses.asdict(preset("smoke")))
    assert module.event_pos_weight() is None
    with pytest.raises(ValueError, match="max_event_pos_weight"):
        WorldModelModule(dataclasses.asdict(preset("smoke")), max_event_pos_weight=0.0)


def test_target_encoder_follows_the_online_one() -> None:
    module = WorldModelModule(dataclasses.asdict(preset("smoke", ema_decay=0.5)))
    model = module.model
    with torch.no_grad():
        for p in model.encoder.parameters():
            p.add_(1.0)
    before = [p.clone() for p in model.target_encoder.parameters()]
    model.update_target()
    for old, new, online in zip(
        before, model.target_encoder.parameters(), model.encoder.parameters(), strict=True
    ):
        torch.testing.assert_close(new, 0.5 * old + 0.5 * online)


def test_learning_rate_decays_from_1e4_to_1e5() -> None:
    module = WorldModelModule(dataclasses.asdict(preset("smoke")), max_steps=10)
    config = module.configure_optimizers()
    optimizer, schedule = config["optimizer"], config["lr_scheduler"]["scheduler"]
    assert optimizer.param_groups[0]["lr"] == 1e-4
    for _ in range(10):
        optimizer.step()
        schedule.step()
    assert abs(optimizer.param_groups[0]["lr"] - 1e-5) < 1e-12


def test_trainer_configs_compose() -> None:
    with initialize_config_dir(config_dir=str(CONFIG_DIR / "trainer"), version_base="1.3"):
        gpu = compose(config_name="gpu")
        cpu = compose(config_name="cpu")
    assert gpu.accelerator == "gpu" and gpu.precision == "bf16-mixed"
    assert cpu.accelerator == "cpu"


def test_event_scores_average_over_the_event_types_that_occur(monkeypatch) -> None:
    from types import SimpleNamespace

    module = WorldModelModule(dataclasses.asdict(preset("smoke")))
    logged: dict[str, float] = {}
    monkeypatch.setattr(module, "log", lambda name, value, **_: logged.update({name: float(value)}))
    h, horizon = module.model.cfg.history, 3
    events = torch.zeros(4, h + horizon, 4)
    events[:2, h + 1, 0] = 1.0  # only the first event type occurs
    perfect = torch.where(events[:, h:] > 0, 10.0, -10.0)  # a predictor that is always right
    valid = torch.ones(4 * horizon, dtype=torch.bool)
    decoded = SimpleNamespace(event_logits=perfect, seg_logits=None)
    module._update_metrics({"events": events}, decoded, h, valid)
    module._log_metrics("val")
    # The three types that never occur have no recall or AUROC: they do not pull the mean to 0.
    assert logged == {"val/event_recall": 1.0, "val/event_precision": 1.0, "val/event_auroc": 1.0}
    logged.clear()
    module._update_metrics({"events": torch.zeros_like(events)}, decoded, h, valid)
    module._log_metrics("val")
    assert logged == {}  # no event in the windows: nothing to score
