# python -m rawmpc_lit.demo env=<scenario>: the IDM/MOBIL expert drives one route.
defaults:
  - env: highway
  - _self_

seed: 0
max_steps: 80        # policy steps (2 Hz): 40 s at most
strip_frames: 8      # frames in the PNG strip, evenly spaced over the drive
gif_scale: 4         # pixels per BEV cell in the GIF
out_dir: reports/figures

hydra:
  run:
    dir: outputs/demo/${env.name}/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
