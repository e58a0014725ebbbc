# @package _global_
# Model-based RL (paper Table 9, "Reinforcement Learning"): RaWMPC's world model, trained as
# for RaWMPC, then an actor-critic trained in its imagination (no further environment samples).
agent:
  name: mbrl
  stages:               # python -m rawmpc_lit.train runs these in order: fn(cfg, run_dir)
    - rawmpc_lit.stages.world_model.world_model_stage
    - rawmpc_lit.lit.imagination_module.train_mbrl
  build: rawmpc_lit.agents.mbrl.build_mbrl        # fn(cfg, run_dir) -> Agent
  steps: ${imagination.steps}      # optimisation steps, sized by the scale preset
                                   # (smoke 3, laptop 60, paper 20000)
  batch_size: ${train.batch_size}  # imagined start states per step (smoke 4, laptop 12, paper 64)
  gamma: 0.95           # discount (the imagined horizon is planner.horizon)
  lam: 0.95             # lambda of the lambda-returns
  entropy: 3.0e-4       # entropy bonus of the actor (its returns are normalised)
  hidden: 128           # MLP width of the actor and the critic
  token_features: 8     # features per state token read by the actor and the critic
  lr_actor: 3.0e-4
  lr_critic: 3.0e-4
  grad_clip: 100.0      # gradient norm clip
