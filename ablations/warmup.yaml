table: 8
title: Share of offline warm-up data
paper_setting: Bench2Drive closed loop on CARLA (220 routes); 1K clips in all, warm-up share varied
notes: >-
  Rows map one to one (0%, 10%, 20%, 30% of the fixed total budget are logged clips; the paper's
  logged trajectories are CARLA expert clips, ours IDM/MOBIL driving). The paper's differences are
  small (0.2-1.4 DS), so at our seed count these claims may well be within the confidence intervals.
paper:
  w0: {DS: 87.34, SR: 69.62}
  w10: {DS: 88.31, SR: 70.48}
  w20: {DS: 88.09, SR: 70.32}
  w30: {DS: 86.95, SR: 68.52}
claims:
  - claim: "A small amount of logged trajectories (10%) yields the best results (DS 88.31 vs 87.34, 88.09, 86.95)"
    metric: DS
    better: w10
    than: [w0, w20, w30]
  - claim: "Further increasing the warm-up ratio begins to degrade performance (20%: DS 88.09; 30%: DS 86.95)"
    metric: DS
    better: w20
    than: [w30]
  - claim: "10% warm-up has the best SR (70.48% vs 69.62%, 70.32%, 68.52%)"
    metric: SR
    better: w10
    than: [w0, w20, w30]
