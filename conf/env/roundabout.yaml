# Two-lane roundabout: enter from the south, leave at the north exit.
name: roundabout
id: rawmpc/roundabout-v0
weather: sunny
config:
  weather: ${..weather}
  time_limit: 25.0
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
