table: 10
title: Event prediction quality of the learned world model
paper_setting: Bench2Drive (CARLA) held-out rollouts, per-event accuracy / recall / precision
notes: >-
  Event mapping: the paper's vehicle collision -> collision_vehicle, static collision ->
  collision_static, running a traffic sign -> rule_violation (ours: speeding above the lane's limit,
  wrong way). The paper's pedestrian-collision column (accuracy 0.96, recall 0.99, precision 0.52)
  cannot be reproduced: highway-env has no pedestrians (in our cost they would fall under
  collision_vehicle, but we do not copy those numbers there). off_road (the paper's off-lane event,
  weighted 10 in the cost but not reported in Table 10) and any_collision (vehicle or static,
  pooled) are extra columns without paper numbers. The paper reports only the full model; the
  no_guidance row is ours, motivated by the paper's Sec. 3.1 statement that semantic guidance
  improves event-prediction accuracy. The full model's L_event weighs each event type's positive
  steps by its negatives over positives in training (train.event_balance, the suite's default: with
  the plain BCE, the rare collisions are predicted at about 0.02 and never reach 0.5); the plain_bce
  row is ours too, the paper's unweighted BCE. any_collision/auroc (ours) shows
  how well a row ranks event steps above the others, whatever the scale of its probabilities, and
  any_collision/auroc_k<k> (ours) does so among the steps k ahead in the rollout only: how far
  ahead the model still tells a collision apart. The paper's absolute claims (accuracy 0.91-0.96
  for every event, recall above precision: a conservative predictor) are not row comparisons and
  are only shown next to the paper's numbers in the report.
paper:
  full:
    collision_vehicle/accuracy: 0.91
    collision_vehicle/recall: 0.84
    collision_vehicle/precision: 0.62
    collision_static/accuracy: 0.93
    collision_static/recall: 0.89
    collision_static/precision: 0.63
    rule_violation/accuracy: 0.91
    rule_violation/recall: 0.84
    rule_violation/precision: 0.68
claims:
  - claim: "Guided by the semantic attention map, when recognizing the vehicle collision event the model focuses more on vehicle areas, improving the accuracy of event predictions"
    metric: collision_vehicle/accuracy
    better: full
    than: [no_guidance]
  - claim: "Semantic guidance improves the accuracy and reliability of (collision) event predictions"
    metric: any_collision/accuracy
    better: full
    than: [no_guidance]
