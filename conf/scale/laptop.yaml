# @package _global_
# The main command's default: an ablation finishes on a 2-core CPU.
model:
  patch_size: 16      # 16 visual tokens
  d_model: 64
  layers: 4
  heads: 4
  ff_mult: 2
  seg_key_dim: 16
train:
  budget: 3000          # sized so that an ablation (12 runs: 4 rows x 3 seeds) fits an hour
  epochs: 8
  steps_per_epoch: 50
  batch_size: 12
  lr: 1.0e-3            # the paper's 1e-4 -> 1e-5 is for ~10^5 steps; 400 steps need larger ones
  lr_min: 1.0e-4
proposer:
  states: 480           # each labelled by ranking 50 candidates with the world model (the cost)
  steps: 1000           # fitting the cVAE to the labels is cheap
  batch_size: 16
imagination:
  steps: 60
eval:
  routes: 3             # x 8 scenarios per agent
  pdms: {routes: 2}
  events: {episodes: 3}
