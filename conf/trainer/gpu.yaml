# Lightning Trainer on one CUDA GPU, bf16 mixed precision where the card supports it.
accelerator: gpu
devices: 1
precision: bf16-mixed
log_every_n_steps: 50
