# python -m rawmpc_lit.sweep ablation=<name>: every row x seed of an ablation (conf/ablation/),
# trained (stage artifacts cached by config hash) and evaluated closed loop, as a Hydra multirun;
# then the report (python -m rawmpc_lit.report ablation=<name>). A rerun resumes: finished
# trainings come from the cache and finished routes from the results store.
defaults:
  - evaluate
  - ablation: horizon
  - _self_
  - hparams_search: null              # or an Optuna study (conf/hparams_search/): see rawmpc_lit.search
  - override hydra/launcher: joblib   # one job per core; basic | joblib | submitit_local | submitit_slurm | ray

sweep_dir: outputs/sweeps/${ablation.name}
results: ${sweep_dir}/results.sqlite
run_id: ${ablation.name}/${ablation.row}/seed${seed}
run_dir: ${sweep_dir}/runs/${ablation.row}/seed${seed}
eval:
  out_dir: ${sweep_dir}/runs/${ablation.row}/seed${seed}/eval
  workers: 1              # the launcher runs jobs in parallel instead
train:
  workers: 1              # the same envs, stepped by one process: the same stage hashes as a bare python -m rawmpc_lit.train
report:
  out_dir: reports
threads: 1                # torch threads per job (the launcher runs one job per core)

hydra:
  mode: MULTIRUN
  sweep:
    dir: ${sweep_dir}/multirun
    subdir: ${ablation.row}/seed${seed}
  callbacks:
    report:
      _target_: rawmpc_lit.sweep.ReportCallback
