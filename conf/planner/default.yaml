# Predictive control (Eq. 1, 6).
horizon: 10             # H
num_candidates: 10      # N
random_candidates: 0    # K random smooth candidates beside the N proposals (ours; 0: the paper's)
stop_candidate: false   # ours (false: the paper's): one more candidate, last, that brakes fully to a standstill and stays, beside the proposals or random candidates
proposal_temperature: 1.0  # scales the prior's std the proposals are drawn with (ours; 1: the paper's; 0: the prior's mean)
action_selection: true  # false: execute the proposal directly (Table 4, last row)
map_check: false        # ours (false: the paper's): raise the predicted static-collision and off-road risk to what the current frame's map shows of each predicted path
vehicle_check: false    # ours (false: the paper's): raise the predicted vehicle-collision risk where the path meets the current frame's vehicles moved on at their velocity
check_clearance: 0.0    # ours, with map_check or vehicle_check [m]: the footprint they check is widened by this on every side (0: the ego's own; the raster places an edge only to within one cell)
vehicle_check_braking: 0.0  # ours, with vehicle_check [m/s²]: the vehicles ahead may also brake at this rate until they stop (0: constant velocity only)
terminal_events: []     # ours ([]: the paper's): events that end a route (here collision_vehicle, collision_static); in the cost they stay once met and stop the rollout's progress counting
calibrated_events: false  # ours (false: the paper's): read the balanced event head's outputs (train.event_balance) as per-step probabilities, its logits shifted by -log of the positives' weight it was trained with
kinematic_ego: false    # ours (false: the paper's): the ego's predicted motion from its known kinematics (the scenario's bicycle model and actuator limits), not the world model's (the proposer's labels are ranked with it too)
event_weights:          # lambda_j (paper: off-road 10, rule 15, collisions 30; planner=highway_scale: x 3)
  collision_vehicle: 30.0
  collision_static: 30.0
  off_road: 10.0
  rule_violation: 15.0
