table: 3
title: Domain shift — trained on Sunny only or Sunny & Rainy, tested on Rainy
paper_setting: Bench2Drive closed loop on CARLA, rainy routes only
notes: >-
  The paper's IL baselines (LAW, WoTE, SimLingo) are represented by our one IL agent, bc; their
  numbers are not copied onto bc (tested on rainy, DS/SR: LAW 34.54/7.09 sunny & rainy,
  23.58/3.56 sunny only; WoTE 36.54/7.85, 28.65/5.21; SimLingo 51.69/13.68, 33.49/8.97). "Sunny &
  Rainy" training is env.weather=[sunny,rainy] (each training episode draws one), "Sunny only" the
  scenarios' default weather; every row is evaluated with eval.weather=rainy. Our rain is noisy /
  dropped raster cells, a shorter sensing range and lower friction, not CARLA's rendered rain. The
  paper's point that RaWMPC degrades less than SimLingo when rainy data is removed compares two
  differences and cannot be written as a one-metric row comparison; the report shows both deltas.
paper:
  rawmpc_mixed: {DS: 53.67, SR: 14.96}
  rawmpc_sunny: {DS: 41.36, SR: 10.83}
claims:
  - claim: "Trained on Sunny only (an unseen rainy target domain), RaWMPC still significantly outperforms the IL baselines"
    metric: DS
    better: rawmpc_sunny
    than: [bc_sunny]
  - claim: "RaWMPC achieves the best DS and SR under both training regimes (Sunny & Rainy)"
    metric: DS
    better: rawmpc_mixed
    than: [bc_mixed]
  - claim: "Imitation-based methods are sensitive to training-domain coverage: when rainy conditions are absent from training their performance drops notably"
    metric: DS
    better: bc_mixed
    than: [bc_sunny]
  - claim: "RaWMPC trained on Sunny & Rainy beats RaWMPC trained on Sunny only on rainy routes (DS 53.67 vs 41.36)"
    metric: DS
    better: rawmpc_mixed
    than: [rawmpc_sunny]
