# The paper's event weights lambda_j x 3 (ours). Eq. 6 weighs them against metres of progress
# per step: about 12 m at highway speed and 2 Hz, some 3 times an urban step (8 m/s). With them
# the privileged oracle leaves the road on 2 of 16 validation routes instead of 5; the learned
# agents collide and leave the road less, and drive less far (README, "The cost's scale").
defaults:
  - default
  - _self_
event_weights:
  collision_vehicle: 90.0
  collision_static: 90.0
  off_road: 30.0
  rule_violation: 45.0
