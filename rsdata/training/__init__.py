"""Training and prediction for the video-to-command models: config, inputs, checkpoints, loop."""

from rsdata.training.config import TrainConfig, TrainingError, load_config

__all__ = ["TrainConfig", "TrainingError", "load_config"]
