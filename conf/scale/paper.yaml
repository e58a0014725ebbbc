# @package _global_
# The paper's world model (4 layers, 8 heads), for a GPU.
model:
  patch_size: 4       # 256 visual tokens
  d_model: 256
  layers: 4
  heads: 8
  ff_mult: 4
  seg_key_dim: 16
train:
  budget: 200000
  epochs: 50
  steps_per_epoch: 2000
  batch_size: 64
  capacity: 10000
proposer:
  states: 20000
  steps: 20000
  batch_size: 64
imagination:
  steps: 20000
eval:
  routes: 25            # x 8 scenarios: 200 routes per agent (Bench2Drive has 220)
  pdms: {routes: 10}
  events: {episodes: 20}
