# @package _global_
# Optuna search over the risk-aware interaction's knobs (Sec. 3.2): the soft-selection
# temperatures, the bad-set size K, the final bad-mode probability (eps2's maximum) and the
# collision weight lambda. Trials are scored on validation routes (seeds 20000+), never on the
# benchmark's reporting seeds (10000+).
hparams_search:
  name: interaction
  metric: DS              # maximised: the mean driving score over the validation routes
  n_trials: 20            # in all: a rerun with the same study runs only the missing ones
  storage: null           # null: SQLite in sweep_dir; or any RDB URL (postgresql://...) for many workers
  seed: 0                 # the TPE sampler's
  pruner:
    _target_: optuna.pruners.MedianPruner
    n_startup_trials: 3
  params:                 # override key -> distribution; "template" formats the drawn value
    train.tau_good: {type: float, low: 0.1, high: 2.0, log: true}
    train.tau_bad: {type: float, low: 0.2, high: 4.0, log: true}
    train.k: {type: int, low: 2, high: 10}
    train.eps2: {type: float, low: 0.1, high: 0.6, template: "[0.0,{}]"}
    planner.event_weights.collision_vehicle: {type: float, low: 10.0, high: 60.0}
  validation:             # overrides of every trial's evaluation
    - eval.first_seed=20000
    - eval.pdms.routes=0
    - eval.events.episodes=0

sweep_dir: outputs/search/${hparams_search.name}
run_id: search/${hparams_search.name}/seed${seed}
hydra:
  mode: RUN
  run:
    dir: ${sweep_dir}
  callbacks: {}
