table: 5
title: Risk-aware interaction sampling
paper_setting: Bench2Drive closed loop on CARLA (220 routes)
notes: >-
  Rows map one to one: risk_aware = "Risk-aware Sampling" (rand / bad / good modes, Eq. 10),
  eps_greedy = "ε-Greedy Sampling" (random with probability ε1, otherwise only good, low-cost
  rollouts), random = "Random Sampling". The training budget and everything else are the same.
paper:
  risk_aware: {DS: 88.31, SR: 70.48}
  eps_greedy: {DS: 83.86, SR: 61.74}
  random: {DS: 70.41, SR: 46.82}
claims:
  - claim: "Replacing risk-aware sampling with ε-greedy or random sampling reduces performance (DS 88.31 vs 83.86, 70.41)"
    metric: DS
    better: risk_aware
    than: [eps_greedy, random]
  - claim: "Pure random sampling further degrades results below ε-greedy (DS 70.41 vs 83.86)"
    metric: DS
    better: eps_greedy
    than: [random]
  - claim: "Risk-aware sampling has the best SR (70.48% vs 61.74%, 46.82%)"
    metric: SR
    better: risk_aware
    than: [eps_greedy, random]
