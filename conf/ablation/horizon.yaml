# @package _global_
# Table 7 — prediction horizon H of the world-model rollout and the cost (Eq. 6). H is also the
# length the world model is trained to predict and the interaction segment length, so it is in both
# training stages' hashes: each row retrains at its H (the paper's H is the model's prediction length).
# Rows share everything else; at 2 Hz, H=10 is 5 s of look-ahead.
ablation:
  name: horizon
  table: 7
  overrides: [eval.pdms.routes=0, eval.events.episodes=0]
  rows:
    h1: [planner.horizon=1]
    h5: [planner.horizon=5]
    h10: [planner.horizon=10]   # explicit: scale presets may set another H
    h15: [planner.horizon=15]
  labels: {h1: "H=1", h5: "H=5", h10: "H=10 (Ours)", h15: "H=15"}
  default: h10
  metrics: [DS, SR]
  row: h10
hydra:
  sweeper:
    params:
      ablation.row: h1,h5,h10,h15
      seed: 0,1,2
