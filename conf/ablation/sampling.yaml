# @package _global_
# Table 5 — interaction sampling of the online world-model training: risk-aware (rand/bad/good),
# eps-greedy (rand w.p. eps1, else good only) and random. Rows share the warm-up share, budget and
# evaluation; train.sampling is in the world-model stage's hash, so each row retrains the world model
# and its proposer, as the paper retrains RaWMPC per strategy.
ablation:
  name: sampling
  table: 5
  overrides: [eval.pdms.routes=0, eval.events.episodes=0]
  rows:
    risk_aware: []
    eps_greedy: [train.sampling=eps_greedy]
    random: [train.sampling=random]
  labels: {risk_aware: "Risk-aware Sampling (Ours)", eps_greedy: "ε-Greedy Sampling", random: "Random Sampling"}
  default: risk_aware
  metrics: [DS, SR]
  row: risk_aware
hydra:
  sweeper:
    params:
      ablation.row: risk_aware,eps_greedy,random
      seed: 0,1,2
