# python -m rawmpc_lit.explain agent=<planning agent>: one decision explained (Fig. 6) + route GIF.
defaults:
  - evaluate
  - _self_

explain:
  scenario: highway
  route_seed: ${eval.first_seed}
  step: 10              # the policy step whose decision is drawn
  max_steps: 200
  out_dir: reports/figures
