# @package _global_
# Table 10 — event-prediction quality of the world model on held-out risky rollouts (only this part
# of the evaluation runs). The full model is the paper's row; w/o semantic guidance is added because
# the paper motivates the Eq. 4 fusion by more accurate event prediction. The full row reuses the
# cached training of Table 1/4's full model; the w/o-guidance row reuses Table 4's training. The
# full model's L_event weighs the rare positive steps up (train.event_balance, the suite's default);
# the plain-BCE row (ours) trains with the paper's unweighted BCE.
ablation:
  name: events
  table: 10
  overrides: [eval.routes=0, eval.pdms.routes=0, eval.events.episodes=6]
  rows:
    full: []
    no_guidance: [model.semantic_guidance=false]
    plain_bce: [train.event_balance=false]
  labels:
    full: "RaWMPC (Ours)"
    no_guidance: "w/o Semantic Guidance"
    plain_bce: "Plain event BCE (paper's L_event)"
  default: full
  metrics:
    - collision_vehicle/accuracy
    - collision_vehicle/recall
    - collision_vehicle/precision
    - collision_static/accuracy
    - collision_static/recall
    - collision_static/precision
    - rule_violation/accuracy
    - rule_violation/recall
    - rule_violation/precision
    - off_road/accuracy
    - off_road/recall
    - off_road/precision
    - any_collision/accuracy
    - any_collision/recall
    - any_collision/precision
    - any_collision/auroc
    - any_collision/auroc_k1   # the AUROC at step k of the rollout: how far ahead it still sees
    - any_collision/auroc_k3
    - any_collision/auroc_k5
    - any_collision/auroc_k10
  row: full
hydra:
  sweeper:
    params:
      ablation.row: full,no_guidance,plain_bce
      seed: 0,1,2
