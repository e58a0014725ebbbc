# @package _global_
# Table 1 — closed-loop comparison of every agent. Rows differ only in `agent=` (the baselines and
# RaWMPC with/without warm-up); all share the scenario suite, seeds and evaluation settings, and each
# agent's training is cached by the hash of the config its stages depend on (mbrl reuses RaWMPC's
# world model). Only the Bench2Drive-style closed loop is evaluated, as in the paper's table.
ablation:
  name: main
  table: 1
  overrides: [eval.pdms.routes=0, eval.events.episodes=0]
  rows:                    # row id -> the overrides that make it (Hydra syntax); [] = the defaults
    idm: [agent=idm]
    bc: [agent=bc]
    ppo: [agent=ppo]
    mbrl: [agent=mbrl]
    rawmpc_nowarmup: [agent=rawmpc_nowarmup]
    rawmpc: []
    oracle: [agent=oracle]
  labels: {idm: "IDM/MOBIL (rule-based)", bc: "IL (behaviour cloning)", ppo: "RL (PPO)", mbrl: "Model-based RL", rawmpc_nowarmup: "RaWMPC w/o Warm-up", rawmpc: "RaWMPC", oracle: "Oracle (privileged)"}
  default: rawmpc          # the paper's full model row: deltas are measured against it
  metrics: [DS, SR, Efficiency, Comfortness]
  row: rawmpc              # the row one sweep job runs (the sweeper sets it)
hydra:
  sweeper:
    params:
      ablation.row: idm,bc,ppo,mbrl,rawmpc_nowarmup,rawmpc,oracle
      seed: 0,1,2
