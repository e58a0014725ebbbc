# Predictive control (Eq. 1, 6).
horizon: 10             # H
num_candidates: 10      # N
random_candidates: 0    # K random smooth candidates beside the N proposals (ours; 0: the paper's)
proposal_temperature: 1.0  # scales the prior's std the proposals are drawn with (ours; 1: the paper's)
action_selection: true  # false: execute the proposal directly (Table 4, last row)
event_weights:          # lambda_j: the paper's (off-road 10, rule 15, collisions 30; planner=paper) x 3.
  # Eq. 6 weighs them against metres of progress per step: about 12 m at highway speed and 2 Hz,
  # some 3 times an urban step (8 m/s). With the paper's, even the privileged oracle leaves the
  # road on 5 of 16 validation routes, against 2 of 16 with these (README, "The cost's scale").
  collision_vehicle: 90.0
  collision_static: 90.0
  off_road: 30.0
  rule_violation: 45.0
