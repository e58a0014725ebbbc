# The paper's event weights lambda_j (Sec. 4: off-road 10, traffic rules 15, collisions 30), for
# progress measured at urban speeds; the default scales them to the highway's (default.yaml).
defaults:
  - default
  - _self_
event_weights:
  collision_vehicle: 30.0
  collision_static: 30.0
  off_road: 10.0
  rule_violation: 15.0
