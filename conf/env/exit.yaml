# Multi-lane highway: cross to the right-most lane and take the exit ramp.
name: exit
id: rawmpc/exit-v0
weather: sunny
config:
  weather: ${..weather}
  time_limit: 35.0
  lanes_count: 4
  vehicles_count: 20
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
