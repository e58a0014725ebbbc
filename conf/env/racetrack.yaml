# Closed two-lane circuit of tight curves, most of one lap.
name: racetrack
id: rawmpc/racetrack-v0
weather: sunny
config:
  weather: ${..weather}
  time_limit: 90.0
  other_vehicles: 4
  lap_share: 0.9
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
