# Lightning Trainer on the CPU (the default).
accelerator: cpu
devices: 1
precision: 32-true
log_every_n_steps: 10
