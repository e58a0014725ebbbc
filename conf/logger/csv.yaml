# @package _global_
# CSV logs in the run directory (the default); nothing goes to W&B.
logger:
  _target_: lightning.pytorch.loggers.CSVLogger
  name: logs
wandb:
  enabled: false
