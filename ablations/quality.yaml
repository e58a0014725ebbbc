table: null
title: Quality bar of risk-aware training and self-evaluation distillation
paper_setting: not a paper table (the paper reports no such comparison); no paper numbers
notes: >-
  Collision is the share of routes with any vehicle or static collision (lower is better), over the
  highway and construction-zone scenarios, on held-out routes (seeds 10000+: how many, the report says above; 20 each by default). CollisionPerKm
  is the number of those routes per km of route driven: routes end at a collision, after 2 s off
  the road or 15 s stuck, so an agent whose routes end early has fewer chances to collide, and
  Collision alone rewards that; OffRoad and Stuck are the shares of routes that ended off the road
  and stuck. random_candidates
  runs the same world model, cost and argmin over N random smooth manoeuvres (the interaction
  sampler's) instead of the cVAE's proposals; proposer_alone executes the first proposal without the
  world model's selection (Table 4's last row); rawmpc_mixed (ours) selects among the 10 proposals
  and 10 random smooth candidates (planner.random_candidates=10): the proposals of one state are
  nearly one sequence, and the selection needs something to choose from. The *_map_check rows
  (ours) are the three rows with planner.map_check=true: each predicted ego path is checked against
  the current frame's road and barriers, which do not move, and the predicted off-road and static
  collision risks are raised to what the map shows; the proposer's labels are ranked by that cost
  too. rawmpc_mixed_map_check is rawmpc_mixed under the check; rawmpc_half_random_map_check selects
  among 5 proposals and 5 random smooth candidates, the same N = 10 as rawmpc and
  random_candidates; proposer_mean_map_check executes the proposer's prior mean decoded
  (planner.proposal_temperature=0), the proposer alone without the noise of one prior sample.
  The *_traffic_check rows (ours) are the three rows with both checks, planner.map_check=true and
  planner.vehicle_check=true: each predicted path is also checked against the current frame's
  vehicles, each moved on at the velocity its frame shows, and the predicted vehicle-collision
  risk is raised where the path meets one; the proposer's labels are ranked by that cost too.
  The *_kinematic_check rows (ours) add planner.kinematic_ego=true: the ego's predicted motion is
  integrated from its known kinematics (the scenario's bicycle model, actuator limits and
  friction) instead of taken from the world model, and the checks read those poses; the
  proposer's labels are ranked with that motion too, and proposer_alone_kinematic_check executes
  that proposer alone. The *_more_labels rows (ours) are rawmpc_traffic_check and
  proposer_alone_traffic_check with the proposer distilled from five times the laptop's labelled
  states (proposer.states=2400 instead of 480, drawn with replacement from the 3000-frame buffer);
  random_candidates_traffic_check uses no proposer and is their reference.
  The *_fitted_steer rows (ours) are rawmpc_kinematic_check and proposer_alone_kinematic_check
  with 2400 labelled states, a proposer that reads and reconstructs steer in the world model's
  units (proposer.steer_scale=0.05, a miss of 0.05 weighing as a pedal miss of 1) with the
  paper's summed reconstruction (proposer.reconstruction=sum), and proposals drawn at twice the
  prior's std (planner.proposal_temperature=2); random_candidates_kinematic_check uses no proposer
  and is their reference.
  Event recall and precision are pooled over the
  held-out risky episodes with a collision (any_collision: vehicle or static), scored at every step
  of the horizon; the target is a recall of at least 0.8. recall_k<k> and precision_k<k> are the
  same at 0.5 among the steps k ahead in the rollout only: a pooled recall can come from a model
  that fires at nearly every step a few steps ahead, at a precision near the share of collision
  steps.
paper: {}
claims:
  - claim: "RaWMPC collides less than the same predictive control over random candidates"
    metric: Collision
    better: rawmpc
    than: [random_candidates]
  - claim: "RaWMPC collides less than the proposer alone (the world model's selection reduces risk)"
    metric: Collision
    better: rawmpc
    than: [proposer_alone]
  - claim: "RaWMPC collides less per km driven than the same predictive control over random candidates"
    metric: CollisionPerKm
    better: rawmpc
    than: [random_candidates]
  - claim: "RaWMPC collides less per km driven than the proposer alone"
    metric: CollisionPerKm
    better: rawmpc
    than: [proposer_alone]
  - claim: "Map-checked, RaWMPC collides less than the same predictive control over random candidates"
    metric: Collision
    better: rawmpc_map_check
    than: [random_candidates_map_check]
  - claim: "Map-checked, RaWMPC collides less than the proposer alone"
    metric: Collision
    better: rawmpc_map_check
    than: [proposer_alone_map_check]
  - claim: "Map-checked, 5 proposals + 5 random candidates collide less than 10 random candidates"
    metric: Collision
    better: rawmpc_half_random_map_check
    than: [random_candidates_map_check]
  - claim: "Map-checked, 5 proposals + 5 random candidates collide less than the proposer alone"
    metric: Collision
    better: rawmpc_half_random_map_check
    than: [proposer_alone_map_check, proposer_mean_map_check]
  - claim: "Map- and traffic-checked, RaWMPC collides less than the same predictive control over random candidates"
    metric: Collision
    better: rawmpc_traffic_check
    than: [random_candidates_traffic_check]
  - claim: "Map- and traffic-checked, RaWMPC collides less than the proposer alone"
    metric: Collision
    better: rawmpc_traffic_check
    than: [proposer_alone_traffic_check]
  - claim: "With the kinematic ego, RaWMPC collides less than the same predictive control over random candidates"
    metric: Collision
    better: rawmpc_kinematic_check
    than: [random_candidates_kinematic_check]
  - claim: "With the kinematic ego, RaWMPC collides less than the proposer alone"
    metric: Collision
    better: rawmpc_kinematic_check
    than: [proposer_alone_kinematic_check]
  - claim: "With five times the labelled states, RaWMPC collides less than the same predictive control over random candidates"
    metric: Collision
    better: rawmpc_more_labels
    than: [random_candidates_traffic_check]
  - claim: "With five times the labelled states, RaWMPC collides less than the proposer alone"
    metric: Collision
    better: rawmpc_more_labels
    than: [proposer_alone_more_labels]
  - claim: "With steer fitted in the world model's units, RaWMPC collides less than the same predictive control over random candidates"
    metric: Collision
    better: rawmpc_fitted_steer
    than: [random_candidates_kinematic_check]
  - claim: "With steer fitted in the world model's units, RaWMPC collides less than the proposer alone"
    metric: Collision
    better: rawmpc_fitted_steer
    than: [proposer_alone_fitted_steer]
