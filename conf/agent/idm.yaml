# @package _global_
# highway-env's IDM/MOBIL rule-based driver on the route (nothing to train).
agent:
  name: idm
  stages: []
  build: rawmpc_lit.agents.privileged.build_idm
