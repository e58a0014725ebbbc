table: 6
title: Action supervision of the proposal network
paper_setting: Bench2Drive closed loop on CARLA (220 routes)
notes: >-
  Rows map one to one: pos_neg = "Pos. & Neg. Actions" (world-model-selected positive, top-K cost
  negatives, W2-InfoNCE), expert = "Expert Actions" (our expert is highway-env's IDM/MOBIL driver, not
  CARLA's privileged expert), positive_only = "Only Positive Actions" (no contrastive term).
paper:
  pos_neg: {DS: 88.31, SR: 70.48}
  expert: {DS: 86.75, SR: 68.25}
  positive_only: {DS: 83.65, SR: 66.52}
claims:
  - claim: "Self-evaluated positives and negatives yield the best performance (DS 88.31 vs 86.75, 83.65)"
    metric: DS
    better: pos_neg
    than: [expert, positive_only]
  - claim: "Using only positive actions further drops performance below expert actions (DS 83.65 vs 86.75)"
    metric: DS
    better: expert
    than: [positive_only]
  - claim: "Pos. & Neg. supervision has the best SR (70.48% vs 68.25%, 66.52%)"
    metric: SR
    better: pos_neg
    than: [expert, positive_only]
