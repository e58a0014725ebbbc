table: 1
title: Closed-loop comparison of all agents (Bench2Drive-style DS, SR, Efficiency, Comfortness)
paper_setting: Bench2Drive closed loop on CARLA (220 routes)
notes: >-
  Our rows are our own agents, not the paper's 22 published methods. rawmpc and rawmpc_nowarmup are
  the paper's "RaWMPC" and "RaWMPC w/o Warm-up" rows (scheme PC), and carry its numbers. bc stands for
  the paper's IL scheme (imitation of an expert: VAD ... HiP-AD, DS 42.35-86.77), ppo and mbrl for its
  RL scheme (Raw2Drive, a world-model RL method, DS 71.36 / SR 50.24); since none of them is the same
  method, their paper numbers are not copied. idm (the rule-based expert that bc imitates) and oracle
  (predictive control with simulator copies, a privileged upper bound) have no counterpart in the
  paper. The pretrained-VLM group (ReAL-AD ... SimLingo) cannot be reproduced: we have no pretrained
  vision-language model. Efficiency here is 100 x ego speed / surrounding traffic speed on our
  highway-env routes, so its absolute level is not comparable to CARLA's. Our suite is 8 highway-env
  scenario families instead of Bench2Drive's 44 CARLA scenarios and 220 routes.
paper:
  rawmpc_nowarmup: {DS: 87.34, SR: 69.62, Efficiency: 203.25, Comfortness: 30.95}
  rawmpc: {DS: 88.31, SR: 70.48, Efficiency: 206.85, Comfortness: 32.65}
claims:
  - claim: "RaWMPC achieves the best overall performance among all compared methods (DS 88.31): it beats the IL and RL baselines on DS"
    metric: DS
    better: rawmpc
    than: [bc, ppo, mbrl]
  - claim: "Even without warm-up, RaWMPC still attains 87.34 DS, surpassing strong recent baselines"
    metric: DS
    better: rawmpc_nowarmup
    than: [bc, ppo, mbrl]
  - claim: "The warm start further improves final performance (DS 87.34 -> 88.31)"
    metric: DS
    better: rawmpc
    than: [rawmpc_nowarmup]
  - claim: "RaWMPC has the best SR (70.48%) among all compared methods"
    metric: SR
    better: rawmpc
    than: [bc, ppo, mbrl]
