# @package _global_
# Predictive control with simulator copies as the world model: the privileged upper bound.
agent:
  name: oracle
  stages: []
  build: rawmpc_lit.agents.privileged.build_oracle
  replan_every: 2       # a decision costs N x H simulator steps; replanning every 1 s keeps it affordable
