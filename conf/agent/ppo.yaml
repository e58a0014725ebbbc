# @package _global_
# RL baseline (Table 1 "RL"): stable-baselines3 PPO on the BEV + ego input and the scenario's
# reward, for (at most) train.budget environment frames over train.envs envs.
agent:
  name: ppo
  stages:
    - rawmpc_lit.agents.ppo.train_ppo
  build: rawmpc_lit.agents.ppo.build_ppo   # fn(cfg, run_dir) -> Agent
  features: 128         # encoder width (the BC baseline's DrivingEncoder)
  lr: 3.0e-4
  n_steps: 256          # per env and rollout (at most; shrunk to split the budget evenly)
  batch_size: 64
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  ent_coef: 0.0
  clip_range: 0.2
  log_std_init: -0.5    # initial Gaussian std exp(-0.5) ~ 0.6 on each action
