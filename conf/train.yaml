# python -m rawmpc_lit.train agent=<name>: the agent's training stages (RaWMPC: warm-up ->
# risk-aware interactive world-model training -> distillation).
defaults:
  - env: highway
  - model: default
  - planner: default
  - trainer: cpu
  - logger: csv
  - eval: default       # the benchmark's settings (python -m rawmpc_lit.evaluate)
  - _self_
  - scale: laptop       # sizes and budgets (after _self_: they override the values below)
  - agent: rawmpc       # rawmpc | rawmpc_nowarmup | idm | bc | ppo | mbrl | oracle (last: may override any)

seed: 0
threads: null          # torch threads (null: torch's default, one per core; 1 for each of several runs side by side); in every stage's cache key, since another count trains other weights
run_dir: outputs/train/${env.name}/${agent.name}/seed${seed}   # links to the agent's artifacts
cache_dir: ${oc.env:RAWMPC_CACHE,outputs/cache}   # stage artifacts by config hash (shared, resumable)

train:
  budget: 3000          # environment frames in all (warm-up included, Table 8)
  warmup_ratio: 0.1     # share of the budget logged by the IDM/MOBIL driver
  sampling: risk_aware  # risk_aware | eps_greedy | random (Table 5)
  epochs: 10            # online collection before each
  steps_per_epoch: 50   # optimisation steps per epoch
  batch_size: 16
  capacity: 10000       # replay buffer [frames]
  num_samples: 50       # N_s candidates ranked per segment
  k: 5
  tau_good: 0.5
  tau_bad: 1.0
  eps1: [1.0, 0.0]      # start, end (linear over the budget)
  eps2: [0.0, 0.3]
  envs: 2               # envs the collection steps in lock-step (env i seeded seed + i)
  workers: null         # processes that step them (null: one per core): RaWMPC's and BC's collection uses at most this many, PPO one per env unless 1; how fast, never what is collected, so in no stage's hash
  branch_rate: 0.0      # ours (0: the paper): chance per segment start of a counterfactual branch (the same state under a contrasting candidate, in a copy of the env; ~H frames out of the budget)
  extra_scenarios: []   # conf/env names whose routes the collection mixes in beside env's (env i of the batch drives scenario i mod 1+len), seen through env's sensor and weather
  lr: 1.0e-4
  lr_min: 1.0e-5
  val_share: 0.0        # ours (0: the paper's): chance that an episode is held out of training; the world model is scored on its windows after every epoch (val/* in the logs)
  val_batches: 10       # batches of held-out windows per validation (with val_share > 0)
  event_balance: true   # L_event's positives weighed by negatives / positives (false: the paper's plain BCE)
  max_event_pos_weight: 100.0   # the cap of that weight

proposer:
  supervision: pos_neg  # pos_neg | positive_only | expert (Table 6)
  latent: 32
  num_samples: 50
  negatives: 5
  positives: 1          # A+ per state: 1 (the paper's, the cheapest); K > 1 (ours): the K cheapest, one drawn per state per batch
  beta_max: 0.1
  reconstruction: mean  # Eq. 14's -log p(A+|z,s): sum (the paper's unit-variance Gaussian NLL) | mean (ours: the squared error averaged over H x 3 values, 1/15 of sum's weight at H = 10)
  steer_scale: 1.0      # Eq. 14's standard deviation of steer (the pedals': 1): the posterior reads, the reconstruction scores steer / this. 1: the paper's (the actions as they come); 0.05 (ours, model.steer_scale's unit): a steer miss weighs as the world model's action encoder weighs steer
  contrastive_weight: 0.1
  tau: 0.3
  lr: 1.0e-3
  states: 4800          # replay-buffer states labelled once by the frozen world model
  steps: 3000           # optimisation steps over the labelled states
  val_share: 0.1        # of the labelled states, held out to score the fit (summary.json)
  batch_size: 16

imagination:
  steps: 300            # actor-critic steps in the world model's imagination (agent=mbrl)

hydra:
  run:
    dir: ${run_dir}
  job:
    chdir: false
