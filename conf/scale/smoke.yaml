# @package _global_
# Tests: seconds on a laptop CPU. Sizes and budgets only; the algorithm is the same.
model:
  patch_size: 32      # 4 visual tokens
  d_model: 32
  layers: 1
  heads: 2
  ff_mult: 2
  seg_key_dim: 8
