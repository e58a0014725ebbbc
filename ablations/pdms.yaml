table: 2
title: NAVSIM-style PDMS and sub-scores (NC, DAC, EP, TTC, C)
paper_setting: NAVSIM navtest (~12K real-world logged samples, nuPlan/OpenScene), non-reactive 4 s rollouts
notes: >-
  Our logged states come from highway-env's IDM/MOBIL driver on held-out routes, so idm (which replays
  what the logging driver would do) is our counterpart of the paper's "Human" row and carries its
  numbers. rawmpc and rawmpc_nowarmup are the paper's "RaWMPC" and "RaWMPC w/o Warm-up" rows. bc stands
  for the IL scheme (DrivingGPT ... GoalFlow, PDMS 82.4-90.3) and ppo/mbrl for RL (the paper has only
  DriveDPO, IL & RL, PDMS 90.0); they are different methods, so no paper numbers are copied for them.
  The oracle is EP's reference planner with other random candidates (seeded by the training seed,
  the reference by the route), so its EP is near 1 but not 1; it has no paper row. The paper
  prints every column in percent; our store keeps PDMS and sub-scores in [0, 1] (x100 to
  compare). Our states are 4 per scenario x 8 highway-env scenarios, not NAVSIM's real-world logs,
  so only the ranking is comparable, not the absolute level.
paper:
  idm: {NC: 100, DAC: 100, EP: 87.5, TTC: 100, C: 99.9, PDMS: 94.8}
  rawmpc_nowarmup: {NC: 98.3, DAC: 98.2, EP: 85.3, TTC: 94.5, C: 99.9, PDMS: 90.5}
  rawmpc: {NC: 98.9, DAC: 98.3, EP: 86.1, TTC: 95.6, C: 99.9, PDMS: 91.3}
claims:
  - claim: "RaWMPC achieves the highest PDMS (91.3) among all learning-based methods"
    metric: PDMS
    better: rawmpc
    than: [bc, ppo, mbrl]
  - claim: "Without warm-up, RaWMPC still reaches 90.5 PDMS, already outperforming previous best methods"
    metric: PDMS
    better: rawmpc_nowarmup
    than: [bc, ppo, mbrl]
  - claim: "The warm start further improves PDMS (90.5 -> 91.3)"
    metric: PDMS
    better: rawmpc
    than: [rawmpc_nowarmup]
