# @package _global_
# RaWMPC trained without the logged warm-up clips (the whole budget is interaction, Table 8's 0%).
agent:
  name: rawmpc_nowarmup
  stages:
    - rawmpc_lit.stages.world_model.world_model_stage
    - rawmpc_lit.stages.labels.labels_stage
    - rawmpc_lit.stages.proposer.proposer_stage
  build: rawmpc_lit.agents.loading.build_rawmpc
  replan_every: 1
train:
  warmup_ratio: 0.0
