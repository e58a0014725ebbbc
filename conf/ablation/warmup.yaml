# @package _global_
# Table 8 — share of the training budget given to logged IDM/MOBIL warm-up clips. As in the paper the
# total sample budget (train.budget, warm-up included) is fixed and only the split changes; the ratio
# is in the world-model stage's hash, so each row retrains. 0% equals agent=rawmpc_nowarmup's setting.
ablation:
  name: warmup
  table: 8
  overrides: [eval.pdms.routes=0, eval.events.episodes=0]
  rows:
    w0: [train.warmup_ratio=0.0]
    w10: []
    w20: [train.warmup_ratio=0.2]
    w30: [train.warmup_ratio=0.3]
  labels: {w0: "0%", w10: "10%", w20: "20%", w30: "30%"}
  default: w10
  metrics: [DS, SR]
  row: w10
hydra:
  sweeper:
    params:
      ablation.row: w0,w10,w20,w30
      seed: 0,1,2
