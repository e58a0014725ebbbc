# @package _global_
# IL baseline (Table 1 "IL"): behaviour cloning of the IDM/MOBIL expert on the BEV + ego input,
# trained on train.budget noisy-expert frames for train.epochs * train.steps_per_epoch steps.
agent:
  name: bc
  stages:
    - rawmpc_lit.agents.bc.train_bc
  build: rawmpc_lit.agents.bc.build_bc   # fn(cfg, run_dir) -> Agent
  features: 128         # encoder width
  lr: 1.0e-3
  weight_decay: 0.0
  noise_steer: 0.1      # std of the noise added to the EXECUTED steer (labels stay clean)
  noise_throttle: 0.1   # std of the noise added to the executed throttle
