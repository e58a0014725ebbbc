# Highway with an on-ramp whose car merges in front of the ego.
name: merge
id: rawmpc/merge-v0
weather: sunny
config:
  weather: ${..weather}
  time_limit: 25.0
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
