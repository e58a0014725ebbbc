# The closed-loop benchmark's settings (python -m rawmpc_lit.evaluate); scale presets size them.
scenarios: [highway, merge, exit, intersection, roundabout, racetrack, construction_zone, emergency_brake]
routes: 5               # route seeds per scenario: first_seed, first_seed + 1, ...
first_seed: 10000       # held out: training episodes are seeded from the run's seed (0, 1, ...)
weather: null           # evaluate in this weather instead of each scenario's own (rainy: Table 3)
workers: null           # processes (null: one per core)
checkpoint_spacing: 50.0  # [m] route segments of the efficiency metric
comfort_window: 20      # simulation frames (2 s at 10 Hz) per comfortness window
trajectories: true      # save each route's trajectory (npz) under out_dir
out_dir: outputs/evaluate/${agent.name}/${env.name}/seed${seed}
pdms:
  routes: 2             # logged states per scenario (one per route seed; 0: no PDMS)
  start: 10             # policy steps into the logged route (5 s)
  steps: 8              # 4 s at 2 Hz
  reference_replan_every: 2   # the oracle planner that is EP's reference
events:
  episodes: 3           # held-out risky episodes per scenario (agents with a world model)
