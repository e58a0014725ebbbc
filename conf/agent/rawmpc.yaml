# @package _global_
# RaWMPC: the risk-aware world model and the distilled cVAE proposer, then predictive control.
agent:
  name: rawmpc
  stages:               # python -m rawmpc_lit.train runs these in order: fn(cfg, run_dir)
    - rawmpc_lit.stages.world_model.world_model_stage
    - rawmpc_lit.stages.labels.labels_stage
    - rawmpc_lit.stages.proposer.proposer_stage
  build: rawmpc_lit.agents.loading.build_rawmpc   # fn(cfg, run_dir) -> Agent
  replan_every: 1       # policy steps of the chosen sequence executed before replanning
