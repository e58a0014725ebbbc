table: 4
title: Ablation of the framework's components
paper_setting: Bench2Drive closed loop on CARLA (220 routes)
notes: >-
  Rows map one to one: full = "Entire RaWMPC", no_guidance = "w/o Semantic Guidance" (no fusion of the
  segmentation attention logits into the event decoder, Eq. 4), no_seg = "w/o Segmentation Decoder"
  (no segmentation branch nor its supervision; cumulative, so also no guidance), no_selection = "w/o
  Action Selection" (the proposer's output is executed without world-model cost ranking).
paper:
  full: {DS: 88.31, SR: 70.48}
  no_guidance: {DS: 82.36, SR: 62.69}
  no_seg: {DS: 70.85, SR: 48.95}
  no_selection: {DS: 61.35, SR: 30.98}
claims:
  - claim: "The entire RaWMPC beats every ablated variant on DS (88.31 vs 82.36, 70.85, 61.35)"
    metric: DS
    better: full
    than: [no_guidance, no_seg, no_selection]
  - claim: "w/o Segmentation Decoder further removes the segmentation branch, resulting in a large degradation (DS 70.85) below w/o Semantic Guidance (82.36)"
    metric: DS
    better: no_guidance
    than: [no_seg]
  - claim: "w/o Action Selection causes the most severe collapse (DS 61.35): selecting actions by evaluating predicted consequences is the key to RaWMPC"
    metric: DS
    better: no_seg
    than: [no_selection]
  - claim: "The entire RaWMPC beats every ablated variant on SR (70.48% vs 62.69%, 48.95%, 30.98%)"
    metric: SR
    better: full
    than: [no_guidance, no_seg, no_selection]
