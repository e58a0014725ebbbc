# python -m rawmpc_lit.evaluate agent=<name> [checkpoint=DIR]: the closed-loop benchmark of one
# agent over the scenario suite. The agent's training run is trained first when it is unfinished.
defaults:
  - train
  - _self_

checkpoint: ${run_dir}            # the agent's training run directory
results: outputs/results.sqlite   # the results store (SQLite); a rerun resumes from it
run_id: ${agent.name}/${env.name}/seed${seed}   # names this evaluation in the store

hydra:
  run:
    dir: ${eval.out_dir}
  job:
    chdir: false
