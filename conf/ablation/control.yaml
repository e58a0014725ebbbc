# @package _global_
# Table 9 — control pattern with the learned world model: predictive control (RaWMPC's proposer +
# world-model selection) vs model-based RL (an actor-critic trained in imagination). Both use the same
# cached world model (its stage hash has no agent key); only the controller on top differs, as in the
# paper.
ablation:
  name: control
  table: 9
  overrides: [eval.pdms.routes=0, eval.events.episodes=0]
  rows:
    predictive: []
    rl: [agent=mbrl]
  labels: {predictive: "Predictive Control (Ours)", rl: "Reinforcement Learning"}
  default: predictive
  metrics: [DS, SR]
  row: predictive
hydra:
  sweeper:
    params:
      ablation.row: predictive,rl
      seed: 0,1,2
