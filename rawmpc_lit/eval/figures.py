"""Explanations of predictive control (like the paper's Fig. 6) and route GIFs.

- ``plan_figure``: at one step of a route, the BEV with every candidate's predicted trajectory
  coloured by its cost (the chosen one drawn thick), the predicted segmentation at t+1 ... t+5 of
  the chosen candidate and of a rejected one (the costliest), and each candidate's cost broken
  down by term (Eq. 6: progress enters negated, events weighted by lambda_j).
- ``route_gif``: the whole route, each frame with the chosen plan's predicted trajectory.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rawmpc_lit import viz
from rawmpc_lit.env.raster import RasterSpec
from rawmpc_lit.planning.controller import Plan


def to_pixels(displacement: np.ndarray, spec: RasterSpec) -> np.ndarray:
    """Ego-frame points ``(..., 2)`` (x forward, y right) [m] -> ``(..., 2)`` (row, col)."""
    return np.stack(spec.pixel_coordinates(displacement[..., 0], displacement[..., 1]), axis=-1)


def plan_figure(
    bev: np.ndarray, plan: Plan, spec: RasterSpec, path: Path, title: str = "", steps: int = 5
) -> Path:
    """The Fig. 6-style explanation of one decision (``plan`` for a batch of one)."""
    cost = plan.cost.total[0].numpy()
    chosen, rejected = int(plan.index[0]), int(np.argmax(cost))
    displacement = plan.prediction.displacement[0].numpy()
    start = np.zeros((displacement.shape[0], 1, 2), dtype=displacement.dtype)
    trajectories = to_pixels(np.concatenate([start, displacement], axis=1), spec)  # from the ego
    seg = plan.prediction.seg_logits
    steps = min(steps, displacement.shape[1])
    rows = 3 if seg is not None else 1
    fig = plt.figure(figsize=(2.0 * max(steps, 4), 2.4 * rows + 1.2))
    grid = fig.add_gridspec(rows, max(steps, 4))
    ax = fig.add_subplot(grid[0, :2])
    ax.imshow(viz.bev_to_rgb(bev), interpolation="nearest")
    colours = plt.cm.viridis((cost - cost.min()) / max(np.ptp(cost), 1e-6))
    for n in np.argsort(-cost):
        width = 3.0 if n == chosen else 1.0
        ax.plot(*trajectories[n, :, ::-1].T, color=colours[n], lw=width, marker=".", ms=2 * width)
    ax.set_xlim(-0.5, spec.cols - 0.5)
    ax.set_ylim(spec.rows - 0.5, -0.5)
    ax.set_title("candidates by cost (thick: chosen)", fontsize=8)
    ax.set_xticks([])
    ax.set_yticks([])
    bars = fig.add_subplot(grid[0, 2:])
    bottom_pos, bottom_neg = np.zeros_like(cost), np.zeros_like(cost)
    for name, value in plan.cost.terms.items():
        v = value[0].numpy()
        base = np.where(v >= 0, bottom_pos, bottom_neg)
        bars.bar(np.arange(len(v)), v, bottom=base, label=name)
        bottom_pos, bottom_neg = bottom_pos + np.maximum(v, 0), bottom_neg + np.minimum(v, 0)
    bars.scatter(np.arange(len(cost)), cost, color="black", marker="_", s=200, label="total")
    bars.axvline(chosen, color="green", lw=0.8, ls="--")
    bars.axvline(rejected, color="crimson", lw=0.8, ls="--")
    bars.set_xlabel("candidate (green: chosen, red: rejected)", fontsize=8)
    bars.set_ylabel("cost", fontsize=8)
    bars.legend(fontsize=6, ncol=3)
    if seg is not None:
        for row, (n, label) in enumerate(((chosen, "chosen"), (rejected, "rejected")), start=1):
            classes = seg[0, n].argmax(dim=1).numpy()
            for k in range(steps):
                ax = fig.add_subplot(grid[row, k])
                ax.imshow(viz.seg_to_rgb(classes[k]), interpolation="nearest")
                ax.set_title(f"{label} #{n}: t+{k + 1}", fontsize=7)
                ax.set_xticks([])
                ax.set_yticks([])
    if title:
        fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_trajectory(image: np.ndarray, pixels: np.ndarray, scale: int, colour) -> np.ndarray:
    """Paint ``pixels`` ``(K, 2)`` (row, col of the unscaled raster) onto an upscaled image."""
    out = image.copy()
    for row, col in np.round((pixels + 0.5) * scale).astype(int):
        r0, c0 = max(row - 1, 0), max(col - 1, 0)
        out[r0 : row + 2, c0 : col + 2] = colour
    return out


def route_gif(
    bevs: Sequence[np.ndarray],
    plans: Sequence[np.ndarray | None],
    spec: RasterSpec,
    path: Path,
    scale: int = 4,
    fps: float = 2.0,
) -> Path:
    """A GIF of a route; ``plans[t]`` the chosen trajectory ``(H, 2)`` in the ego frame, if any."""
    frames = []
    for bev, trajectory in zip(bevs, plans, strict=True):
        image = viz.upscale(viz.bev_to_rgb(bev), scale)
        if trajectory is not None:
            image = draw_trajectory(image, to_pixels(trajectory, spec), scale, (250, 220, 40))
        frames.append(image)
    return viz.save_gif(frames, path, fps)
