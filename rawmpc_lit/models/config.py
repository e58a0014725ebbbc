"""Sizes and switches of the world model (set by the ``scale`` and ``model`` config groups)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from omegaconf import OmegaConf

from rawmpc_lit.env.events import EVENT_TYPES
from rawmpc_lit.env.raster import DEFAULT_SENSOR, SEG_CLASSES
from rawmpc_lit.paths import CONFIG_DIR


@dataclass(frozen=True)
class WorldModelConfig:
    raster_size: int = 64
    bev_channels: int = len(DEFAULT_SENSOR.channels)
    patch_size: int = 16
    """BEV patch side in cells: ``(raster_size / patch_size)²`` visual tokens per frame."""
    d_model: int = 128
    layers: int = 4
    heads: int = 8
    ff_mult: int = 2
    ego_tokens: int = 4
    action_tokens: int = 3
    steer_scale: float = 0.05
    """The action encoder reads ``steer / steer_scale``: the steering that drives (lane changes
    0.04-0.12 of the [-1, 1] range) is then about as large as the pedals' inputs."""
    ego_target_scales: tuple[float, float, float, float] = (30.0, 50.0, 2.0, 0.1)
    """Normalisers of the ego decoder's targets (speed [m/s], dx, dy [m] in the current ego
    frame, heading change [rad]): each target's squared error in ``L_ego`` is in these units, so
    they weigh the targets against each other."""
    history: int = 5
    """Observed steps the world model conditions on."""
    max_horizon: int = 16
    seg_key_dim: int = 16
    """Width of the per-cell keys the segmentation masks are read from."""
    semantic_guidance: bool = True
    """Eq. 4: fuse the segmentation attention logits into the event decoder."""
    seg_decoder: bool = True
    """The segmentation branch and its supervision (Table 4, 'w/o segmentation decoder')."""
    decode_observed: bool = True
    """The decoders' losses also read the observed current state (step 0), not only the predicted
    ones: the encoder learns what the decoders need from the frames themselves."""
    seg_class_balance: bool = True
    """``L_cls`` of Eq. 8 weighs each class's cells by the inverse square root of its share of the
    batch's cells, as SegViT's per-mask losses weigh every class alike; false: a plain per-cell
    cross-entropy, which the road and off-road cells dominate (vehicles are about 1 % of them)."""
    ema_decay: float = 0.99
    """Decay of the target encoder that produces L_world's targets."""
    residual_dynamics: bool = True
    """Each rollout step predicts the change of the state tokens, near zero at initialisation (the
    untrained rollout about holds the current state); false: the next state itself."""

    def __post_init__(self) -> None:
        if self.raster_size % self.patch_size:
            raise ValueError(
                f"patch_size {self.patch_size} must divide raster_size {self.raster_size}"
            )
        if self.d_model % self.heads:
            raise ValueError(f"heads {self.heads} must divide d_model {self.d_model}")
        object.__setattr__(self, "ego_target_scales", tuple(self.ego_target_scales))
        if len(self.ego_target_scales) != 4 or min(self.ego_target_scales) <= 0:
            raise ValueError(
                f"ego_target_scales must be 4 positive numbers, got {self.ego_target_scales}"
            )
        if self.steer_scale <= 0:
            raise ValueError(f"steer_scale must be positive, got {self.steer_scale}")
        if self.history < 1 or self.max_horizon < 1:
            raise ValueError("history and max_horizon must be >= 1")

    @property
    def grid(self) -> int:
        return self.raster_size // self.patch_size

    @property
    def visual_tokens(self) -> int:
        return self.grid**2

    @property
    def state_tokens(self) -> int:
        return self.visual_tokens + self.ego_tokens

    @property
    def block_tokens(self) -> int:
        """Tokens of one time step: the state and the action taken in it."""
        return self.state_tokens + self.action_tokens

    @property
    def num_classes(self) -> int:
        return len(SEG_CLASSES)

    @property
    def num_events(self) -> int:
        return len(EVENT_TYPES)


def scale_preset(scale: str, **overrides: Any) -> WorldModelConfig:
    """The world-model sizes of a scale preset (``conf/scale/<scale>.yaml``), with overrides."""
    sizes = OmegaConf.to_container(OmegaConf.load(CONFIG_DIR / "scale" / f"{scale}.yaml").model)
    return WorldModelConfig(**{**sizes, **overrides})
