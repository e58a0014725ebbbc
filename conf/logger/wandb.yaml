# @package _global_
# Weights & Biases: training curves (Lightning's WandbLogger), each evaluation's summary and each
# ablation's table and figure, grouped by ablation and tagged by row. Offline unless you set
# wandb.mode=online logger.offline=false (then `wandb login` first); offline runs sync later with
#   wandb sync outputs/wandb/wandb/offline-run-*    (and <stage dir>/wandb/offline-run-*)
logger:
  _target_: lightning.pytorch.loggers.WandbLogger
  project: ${wandb.project}
  entity: ${wandb.entity}
  offline: true          # false (with wandb.mode=online) to log training curves online
wandb:
  enabled: true
  project: rawmpc_lit
  entity: null            # set it (and wandb.mode=online) to save the dashboard report too
  mode: offline           # offline | online | disabled
  dir: outputs/wandb
