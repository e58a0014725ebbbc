table: 7
title: Prediction horizon H
paper_setting: Bench2Drive closed loop on CARLA (220 routes)
notes: >-
  Rows map one to one (H = 1, 5, 10, 15 world-model steps). Our policy runs at 2 Hz, so H=10 is 5 s
  of look-ahead; the paper does not state its step length. Each row retrains the world model and the
  proposer at its horizon, since H is also the prediction length they are trained for.
paper:
  h1: {DS: 57.85, SR: 28.64}
  h5: {DS: 74.98, SR: 49.52}
  h10: {DS: 88.31, SR: 70.48}
  h15: {DS: 82.34, SR: 62.38}
claims:
  - claim: "Increasing to H=10 yields the best results; H=15 degrades (DS 88.31 vs 57.85, 74.98, 82.34)"
    metric: DS
    better: h10
    than: [h1, h5, h15]
  - claim: "Short horizons fail to capture delayed consequences: H=1 is worse than H=5 (DS 57.85 vs 74.98)"
    metric: DS
    better: h5
    than: [h1]
  - claim: "H=10 has the best SR (70.48% vs 28.64%, 49.52%, 62.38%)"
    metric: SR
    better: h10
    than: [h1, h5, h15]
