# @package _global_
# The quality bar of risk-aware training and distillation (not a paper table): does predictive
# control over the distilled proposals collide less than the same predictive control over random
# smooth candidates, and than the proposer alone? All three rows share one training per seed (the
# candidate source and action_selection are in no stage's hash); they differ only in how the
# N candidates are made and whether the world model picks among them. Highway (the training
# scenario) and the construction zone (a closed lane: static obstacles never seen in training, unless
# train.extra_scenarios=[construction_zone]),
# 20 routes each, over 5 training seeds (3 left every difference's interval too wide to read).
# Event prediction is scored once, on the rawmpc row (the world model is shared). rawmpc_mixed
# (ours, not the paper's) selects among the 10 proposals and 10 random smooth candidates.
# The *_map_check rows (ours) are the first three again with
# planner.map_check=true: the predicted paths checked against the current frame's road and
# barriers, in the selection and in the proposer's labels (the proposer distils again, once per
# seed, shared by every checked row that uses it; the world model is the same). Three more
# checked rows (ours): the proposals with 10 random candidates beside them, 5 proposals with 5
# random candidates (the same N = 10 as the other rows), and the proposer alone executing its
# prior's mean (planner.proposal_temperature=0; one candidate, so the world model rolls out one).
# The *_traffic_check rows (ours) are the first three again with both checks,
# planner.map_check=true and planner.vehicle_check=true: the predicted paths also checked against
# the current frame's vehicles moved on at their velocity (the proposer distils once more).
# The *_kinematic_check rows (ours) add planner.kinematic_ego=true: the checks read the ego's
# poses from its known kinematics, in the selection and in the proposer's labels (the proposer
# distils once more; proposer_alone_kinematic_check executes it alone).
# The *_more_labels rows (ours) are rawmpc_traffic_check and proposer_alone_traffic_check with the
# proposer distilled from five times the laptop's labelled states (proposer.states=2400 of the
# 3000-frame buffer, drawn with replacement; a budget, not the algorithm: the paper scale labels
# 20000); random_candidates_traffic_check, which uses no proposer, is their reference.
# The *_fitted_steer rows (ours) are the kinematic rows with 2400 labelled states and a proposer
# that reads and reconstructs steer in the world model's units (proposer.steer_scale=0.05) with
# the paper's summed reconstruction, its proposals drawn at twice the prior's std (the proposer
# distils once more); random_candidates_kinematic_check, which uses no proposer, is their reference.
ablation:
  name: quality
  table: null
  rows:
    rawmpc: []
    random_candidates: [agent.build=rawmpc_lit.agents.loading.build_random_candidates, eval.events.episodes=0]
    proposer_alone: [planner.action_selection=false, eval.events.episodes=0]
    rawmpc_mixed: [planner.random_candidates=10, eval.events.episodes=0]
    rawmpc_map_check: [planner.map_check=true, eval.events.episodes=0]
    random_candidates_map_check: [agent.build=rawmpc_lit.agents.loading.build_random_candidates, planner.map_check=true, eval.events.episodes=0]
    proposer_alone_map_check: [planner.action_selection=false, planner.map_check=true, eval.events.episodes=0]
    rawmpc_mixed_map_check: [planner.random_candidates=10, planner.map_check=true, eval.events.episodes=0]
    rawmpc_half_random_map_check: [planner.num_candidates=5, planner.random_candidates=5, planner.map_check=true, eval.events.episodes=0]
    proposer_mean_map_check: [planner.action_selection=false, planner.proposal_temperature=0, planner.num_candidates=1, planner.map_check=true, eval.events.episodes=0]
    rawmpc_traffic_check: [planner.map_check=true, planner.vehicle_check=true, eval.events.episodes=0]
    random_candidates_traffic_check: [agent.build=rawmpc_lit.agents.loading.build_random_candidates, planner.map_check=true, planner.vehicle_check=true, eval.events.episodes=0]
    proposer_alone_traffic_check: [planner.action_selection=false, planner.map_check=true, planner.vehicle_check=true, eval.events.episodes=0]
    rawmpc_kinematic_check: [planner.map_check=true, planner.vehicle_check=true, planner.kinematic_ego=true, eval.events.episodes=0]
    random_candidates_kinematic_check: [agent.build=rawmpc_lit.agents.loading.build_random_candidates, planner.map_check=true, planner.vehicle_check=true, planner.kinematic_ego=true, eval.events.episodes=0]
    proposer_alone_kinematic_check: [planner.action_selection=false, planner.map_check=true, planner.vehicle_check=true, planner.kinematic_ego=true, eval.events.episodes=0]
    rawmpc_more_labels: [planner.map_check=true, planner.vehicle_check=true, proposer.states=2400, eval.events.episodes=0]
    proposer_alone_more_labels: [planner.action_selection=false, planner.map_check=true, planner.vehicle_check=true, proposer.states=2400, eval.events.episodes=0]
    rawmpc_fitted_steer: [planner.map_check=true, planner.vehicle_check=true, planner.kinematic_ego=true, proposer.states=2400, proposer.steer_scale=0.05, proposer.reconstruction=sum, planner.proposal_temperature=2, eval.events.episodes=0]
    proposer_alone_fitted_steer: [planner.action_selection=false, planner.map_check=true, planner.vehicle_check=true, planner.kinematic_ego=true, proposer.states=2400, proposer.steer_scale=0.05, proposer.reconstruction=sum, planner.proposal_temperature=2, eval.events.episodes=0]
  labels: {rawmpc: "RaWMPC (proposals + selection)", random_candidates: "Random candidates + selection", proposer_alone: "Proposer alone", rawmpc_mixed: "RaWMPC, + 10 random candidates (ours)", rawmpc_map_check: "RaWMPC, map-checked (ours)", random_candidates_map_check: "Random candidates + selection, map-checked (ours)", proposer_alone_map_check: "Proposer alone, distilled map-checked (ours)", rawmpc_mixed_map_check: "RaWMPC, + 10 random candidates, map-checked (ours)", rawmpc_half_random_map_check: "RaWMPC, 5 proposals + 5 random candidates, map-checked (ours)", proposer_mean_map_check: "Proposer alone, the prior's mean, map-checked (ours)", rawmpc_traffic_check: "RaWMPC, map- and traffic-checked (ours)", random_candidates_traffic_check: "Random candidates + selection, map- and traffic-checked (ours)", proposer_alone_traffic_check: "Proposer alone, distilled map- and traffic-checked (ours)", rawmpc_kinematic_check: "RaWMPC, map- and traffic-checked, kinematic ego (ours)", random_candidates_kinematic_check: "Random candidates + selection, map- and traffic-checked, kinematic ego (ours)", proposer_alone_kinematic_check: "Proposer alone, distilled map- and traffic-checked with the kinematic ego (ours)", rawmpc_more_labels: "RaWMPC, map- and traffic-checked, 5x labelled states (ours)", proposer_alone_more_labels: "Proposer alone, map- and traffic-checked, 5x labelled states (ours)", rawmpc_fitted_steer: "RaWMPC, kinematic-checked, 5x labels, steer fitted in the world model's units, proposals at 2x the prior's std (ours)", proposer_alone_fitted_steer: "Proposer alone, the same proposer and proposals (ours)"}
  default: rawmpc
  metrics: [Collision, CollisionPerKm, OffRoad, Stuck, RC, DS, any_collision/recall, any_collision/precision, any_collision/mean_p_pos, any_collision/mean_p_neg, any_collision/auroc, any_collision/auroc_k1, any_collision/auroc_k3, any_collision/recall_k1, any_collision/precision_k1, any_collision/recall_k5, any_collision/precision_k5]
  row: rawmpc
eval:                   # plain values, not row overrides: the command line may shrink them
  scenarios: [highway, construction_zone]
  routes: 20
  pdms: {routes: 0}
  events: {episodes: 10}
hydra:
  sweeper:
    params:
      ablation.row: rawmpc,random_candidates,proposer_alone,rawmpc_mixed,rawmpc_map_check,random_candidates_map_check,proposer_alone_map_check,rawmpc_mixed_map_check,rawmpc_half_random_map_check,proposer_mean_map_check,rawmpc_traffic_check,random_candidates_traffic_check,proposer_alone_traffic_check,rawmpc_kinematic_check,random_candidates_kinematic_check,proposer_alone_kinematic_check,rawmpc_more_labels,proposer_alone_more_labels,rawmpc_fitted_steer,proposer_alone_fitted_steer
      seed: 0,1,2,3,4
