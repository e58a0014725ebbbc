# @package _global_
# Table 2 — NAVSIM-style PDMS and its sub-scores on short non-reactive rollouts from logged states.
# Rows are the agents of Table 1 (same cached training: the overrides below change evaluation only,
# which no training stage depends on); only PDMS is evaluated, on 4 logged states per scenario.
# idm is the logging driver, our counterpart of NAVSIM's "Human" row; the oracle is EP's reference.
ablation:
  name: pdms
  table: 2
  overrides: [eval.routes=0, eval.events.episodes=0, eval.pdms.routes=4]
  rows:
    idm: [agent=idm]
    bc: [agent=bc]
    ppo: [agent=ppo]
    mbrl: [agent=mbrl]
    rawmpc_nowarmup: [agent=rawmpc_nowarmup]
    rawmpc: []
    oracle: [agent=oracle]
  labels: {idm: "IDM/MOBIL (logging driver)", bc: "IL (behaviour cloning)", ppo: "RL (PPO)", mbrl: "Model-based RL", rawmpc_nowarmup: "RaWMPC w/o Warm-up", rawmpc: "RaWMPC", oracle: "Oracle (privileged)"}
  default: rawmpc
  metrics: [NC, DAC, EP, TTC, C, PDMS]
  row: rawmpc
hydra:
  sweeper:
    params:
      ablation.row: idm,bc,ppo,mbrl,rawmpc_nowarmup,rawmpc,oracle
      seed: 0,1,2
