"""Driving demo: ``python -m rawmpc_lit.demo env=<scenario>``.

highway-env's IDM/MOBIL driver drives one route of the scenario; the BEV frames it saw are written
to ``reports/figures/demo_<scenario>.png`` (a strip, events in red) and ``.gif``.
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from rawmpc_lit import viz
from rawmpc_lit.env import make_env_from_cfg
from rawmpc_lit.paths import CONFIG_DIR

log = logging.getLogger(__name__)


def drive(cfg: DictConfig) -> dict:
    """Run the expert for one episode; return its frames, events and outcome."""
    env = make_env_from_cfg(OmegaConf.to_container(cfg.env, resolve=True), expert_in_info=True)
    try:
        obs, info = env.reset(seed=cfg.seed)
        frames, events, times = [obs["bev"]], [[]], [0.0]
        for _ in range(cfg.max_steps):
            obs, _, terminated, truncated, info = env.step(info["expert_action"])
            frames.append(obs["bev"])
            events.append([name for name, fired in info["events"].items() if fired])
            times.append(info["time"])
            if terminated or truncated:
                break
    finally:
        env.close()
    return {"frames": frames, "events": events, "times": times, "info": info}


def write_figures(cfg: DictConfig, run: dict) -> tuple[Path, Path]:
    out_dir = Path(cfg.out_dir)
    name = f"demo_{cfg.env.name}"
    images = [viz.bev_to_rgb(f) for f in run["frames"]]
    marked = [viz.mark_events(im, bool(ev)) for im, ev in zip(images, run["events"], strict=True)]
    picks = np.unique(np.linspace(0, len(images) - 1, cfg.strip_frames).round().astype(int))
    # Always show the frames where something happened.
    picks = sorted(set(picks) | {i for i, ev in enumerate(run["events"]) if ev})[
        -cfg.strip_frames :
    ]
    titles = [
        f"t={run['times'][i]:.1f}s" + ("".join(f"\n!{e}" for e in run["events"][i])) for i in picks
    ]
    info = run["info"]
    caption = (
        f"{cfg.env.id} seed={cfg.seed} weather={cfg.env.weather}: route completion "
        f"{100 * info['route_completion']:.0f}%, end: {info['termination'] or 'time limit'}"
    )
    strip = viz.save_strip([marked[i] for i in picks], titles, out_dir / f"{name}.png", caption)
    fps = 2.0
    gif = viz.save_gif(
        [viz.upscale(im, cfg.gif_scale) for im in marked], out_dir / f"{name}.gif", fps
    )
    return strip, gif


@hydra.main(config_path=str(CONFIG_DIR), config_name="demo", version_base="1.3")
def main(cfg: DictConfig) -> None:
    run = drive(cfg)
    strip, gif = write_figures(cfg, run)
    info = run["info"]
    log.info(
        "%s: %d steps, route completion %.0f%%, events %s, end: %s",
        cfg.env.id,
        len(run["frames"]) - 1,
        100 * info["route_completion"],
        {k: v for k, v in info["event_counts"].items() if v},
        info["termination"] or "time limit",
    )
    log.info("wrote %s and %s", strip, gif)


if __name__ == "__main__":
    main()
