"""The driving demo writes its strip and GIF."""

from __future__ import annotations

import imageio.v2 as imageio
from hydra import compose, initialize_config_dir

from rawmpc_lit.demo import drive, write_figures
from rawmpc_lit.paths import CONFIG_DIR


def test_demo_writes_png_strip_and_gif(tmp_path) -> None:
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose(
            config_name="demo",
            overrides=[
                "env=emergency_brake",
                "max_steps=12",
                f"out_dir={tmp_path}",
                "strip_frames=4",
            ],
        )
    run = drive(cfg)
    assert 2 <= len(run["frames"]) <= 13
    strip, gif = write_figures(cfg, run)
    assert strip == tmp_path / "demo_emergency_brake.png" and strip.stat().st_size > 5_000
    frames = imageio.mimread(gif)
    assert len(frames) == len(run["frames"])
    assert frames[0].shape[:2] == (64 * cfg.gif_scale, 64 * cfg.gif_scale)
