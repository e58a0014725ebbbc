# Weights & Biases; offline unless you set offline=false (then `wandb login` first).
# Offline runs sync later with: wandb sync <run_dir>/wandb/offline-run-*
_target_: lightning.pytorch.loggers.WandbLogger
project: rawmpc_lit
offline: true
