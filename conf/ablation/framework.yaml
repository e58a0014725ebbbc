# @package _global_
# Table 4 — framework components. w/o semantic guidance drops the Eq. 4 fusion; w/o segmentation
# decoder drops the segmentation branch and its loss (and with it the guidance, as in the paper's
# cumulative rows); both retrain the world model. w/o action selection executes the proposer's first
# proposal: planner.action_selection is in no stage's hash, so it reuses the full row's training.
ablation:
  name: framework
  table: 4
  overrides: [eval.pdms.routes=0, eval.events.episodes=0]
  rows:
    full: []
    no_guidance: [model.semantic_guidance=false]
    no_seg: [model.seg_decoder=false, model.semantic_guidance=false]
    no_selection: [planner.action_selection=false]
  labels: {full: "Entire RaWMPC (Ours)", no_guidance: "w/o Semantic Guidance", no_seg: "w/o Segmentation Decoder", no_selection: "w/o Action Selection"}
  default: full
  metrics: [DS, SR]
  row: full
hydra:
  sweeper:
    params:
      ablation.row: full,no_guidance,no_seg,no_selection
      seed: 0,1,2
