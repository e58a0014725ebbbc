# python -m rawmpc_lit.report ablation=<name>: the ablation's table from its sweep's results.
defaults:
  - sweep
  - _self_

hydra:
  mode: RUN
  run:
    dir: ${sweep_dir}/report
  callbacks: {}
