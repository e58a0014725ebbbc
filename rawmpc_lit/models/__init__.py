"""Plain ``nn.Module``s: encoders, the transformer world model and its decoders."""

from rawmpc_lit.models.config import WorldModelConfig
from rawmpc_lit.models.world_model import Decoded, Prediction, WorldModel, world_model_losses

__all__ = ["Decoded", "Prediction", "WorldModel", "WorldModelConfig", "world_model_losses"]
