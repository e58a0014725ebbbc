# @package _global_
# Table 3 — weather-induced domain shift: every row is evaluated on rainy only (eval.weather=rainy).
# Rows differ in the agent (IL = bc, as the paper's IL baselines; RaWMPC) and in the training data:
# sunny only (the scenarios' default, so these rows reuse Table 1's cached training) or a per-episode
# mix of sunny and rainy (env.weather is part of the training hash: new training). Like the paper,
# there is no sunny-evaluated reference row.
ablation:
  name: shift
  table: 3
  overrides: [eval.weather=rainy, eval.pdms.routes=0, eval.events.episodes=0]
  rows:
    bc_mixed: [agent=bc, "env.weather=[sunny,rainy]"]
    bc_sunny: [agent=bc]
    rawmpc_mixed: ["env.weather=[sunny,rainy]"]
    rawmpc_sunny: []
  labels: {bc_mixed: "IL (BC), Sunny & Rainy", bc_sunny: "IL (BC), Sunny only", rawmpc_mixed: "RaWMPC, Sunny & Rainy", rawmpc_sunny: "RaWMPC, Sunny only"}
  default: rawmpc_mixed
  metrics: [DS, SR]
  row: rawmpc_mixed
hydra:
  sweeper:
    params:
      ablation.row: bc_mixed,bc_sunny,rawmpc_mixed,rawmpc_sunny
      seed: 0,1,2
