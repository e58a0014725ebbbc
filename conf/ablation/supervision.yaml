# @package _global_
# Table 6 — supervision of the cVAE proposer: self-evaluated positives and negatives (InfoNCE),
# IDM/MOBIL expert actions, or positives only. Only the proposer stage depends on proposer.*, so all
# rows reuse one cached world model and retrain just the proposer, matching the paper, which varies
# only the policy-learning data.
ablation:
  name: supervision
  table: 6
  overrides: [eval.pdms.routes=0, eval.events.episodes=0]
  rows:
    pos_neg: []
    expert: [proposer.supervision=expert]
    positive_only: [proposer.supervision=positive_only]
  labels: {pos_neg: "Pos. & Neg. Actions (Ours)", expert: "Expert Actions", positive_only: "Only Positive Actions"}
  default: pos_neg
  metrics: [DS, SR]
  row: pos_neg
hydra:
  sweeper:
    params:
      ablation.row: pos_neg,expert,positive_only
      seed: 0,1,2
