"""Pictures of BEV frames: colour maps, event marks, PNG strips and GIFs."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import imageio.v2 as imageio
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from rawmpc_lit.env.raster import BEV_CHANNELS, SEG_CLASSES

SEG_COLOURS = np.array(
    [
        [40, 44, 52],  # off_road
        [110, 110, 110],  # road
        [235, 235, 235],  # marking
        [66, 135, 245],  # vehicle
        [60, 200, 90],  # ego
        [245, 150, 40],  # obstacle
    ],
    dtype=np.uint8,
)
EVENT_COLOUR = np.array([230, 40, 40], dtype=np.uint8)
assert len(SEG_COLOURS) == len(SEG_CLASSES)


def seg_to_rgb(seg: np.ndarray) -> np.ndarray:
    """``(H, W)`` class map to an ``(H, W, 3)`` uint8 image."""
    return SEG_COLOURS[seg]


def bev_to_rgb(bev: np.ndarray) -> np.ndarray:
    """``(C, H, W)`` BEV (first five channels: road, marking, vehicles, ego, obstacles) to RGB."""
    layers = np.clip(bev[: len(BEV_CHANNELS)], 0, 1)  # the velocity channels are not drawn
    base = SEG_COLOURS[0] * (1 - layers[0, ..., None]) + SEG_COLOURS[1] * layers[0, ..., None]
    for channel, colour in ((1, 2), (2, 3), (4, 5), (3, 4)):
        alpha = layers[channel, ..., None]
        base = base * (1 - alpha) + SEG_COLOURS[colour] * alpha
    return base.astype(np.uint8)


def mark_events(image: np.ndarray, fired: bool, border: int = 2) -> np.ndarray:
    """A copy of ``image`` with a red border when an event fired."""
    out = image.copy()
    if fired:
        out[:border], out[-border:], out[:, :border], out[:, -border:] = (EVENT_COLOUR,) * 4
    return out


def upscale(image: np.ndarray, factor: int) -> np.ndarray:
    return np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)


def save_gif(frames: Sequence[np.ndarray], path: Path, fps: float) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimsave(path, list(frames), duration=1.0 / fps, loop=0)
    return path


def save_strip(
    images: Sequence[np.ndarray], titles: Sequence[str], path: Path, suptitle: str = ""
) -> Path:
    """A row of frames with a caption under each."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, len(images), figsize=(2.2 * len(images), 2.9), squeeze=False)
    for ax, image, title in zip(axes[0], images, titles, strict=True):
        ax.imshow(image, interpolation="nearest")
        ax.set_title(title, fontsize=7, color="crimson" if "!" in title else "black")
        ax.set_xticks([])
        ax.set_yticks([])
    if suptitle:
        fig.suptitle(suptitle, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
