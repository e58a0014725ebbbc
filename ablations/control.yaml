table: 9
title: Control pattern with the learned world model
paper_setting: Bench2Drive closed loop on CARLA (220 routes)
notes: >-
  predictive = "Predictive Control" (RaWMPC), rl = "Reinforcement Learning": model-based RL, an
  actor-critic trained in imagination in the same learned world model, with the planner's per-step
  risk-aware cost (Eq. 5-6) negated as its reward. The paper does not detail its RL algorithm; ours
  is a Dreamer-style lambda-return actor-critic.
paper:
  predictive: {DS: 88.31, SR: 70.48}
  rl: {DS: 73.58, SR: 51.85}
claims:
  - claim: "Predictive control achieves substantially higher performance than model-based RL (DS 88.31 vs 73.58)"
    metric: DS
    better: predictive
    than: [rl]
  - claim: "Predictive control achieves substantially higher SR than model-based RL (70.48% vs 51.85%)"
    metric: SR
    better: predictive
    than: [rl]
