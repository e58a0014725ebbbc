# @package _global_
# Tests: seconds on a laptop CPU. Sizes and budgets only; the algorithm is the same.
model:
  patch_size: 32      # 4 visual tokens
  d_model: 32
  layers: 1
  heads: 2
  ff_mult: 2
  seg_key_dim: 8
planner:
  horizon: 3
train:
  budget: 160
  epochs: 2
  steps_per_epoch: 2
  batch_size: 4
  num_samples: 10
  capacity: 500
proposer:
  num_samples: 10
  states: 8
  steps: 3
  batch_size: 4
imagination:
  steps: 3
eval:
  scenarios: [highway]
  routes: 1
  pdms: {routes: 1}
  events: {episodes: 1}
