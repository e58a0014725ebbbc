"""WorldModelModule: fits with Lightning on the CPU, logs its metrics, checkpoints and reloads."""

from __future__ import annotations

import dataclasses

import lightning as L
import torch
from helpers import crash_windows, preset
from hydra import compose, initialize_config_dir
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger
from torch.utils.data import DataLoader, StackDataset

from rawmpc_lit.lit.world_model_module import WorldModelModule
from rawmpc_lit.paths import CONFIG_DIR


def loader(windows: dict[str, torch.Tensor]) -> DataLoader:
    return DataLoader(StackDataset(**windows), batch_size=4)


def test_fit_logs_metrics_and_checkpoint_reloads(tmp_path) -> None:
    torch.manual_seed(0)
    windows = crash_windows()
    module = WorldModelModule(dataclasses.asdict(preset("smoke")), lr=1e-3, max_steps=4)
    checkpoint = ModelCheckpoint(dirpath=tmp_path / "ckpt", save_last=True)
    trainer = L.Trainer(
        accelerator="cpu",
        max_steps=4,
        limit_val_batches=1,
        val_check_interval=2,
        logger=CSVLogger(tmp_path),
        callbacks=[checkpoint],
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    trainer.fit(module, loader(windows), loader(windows))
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
