# A lead car in the ego's lane brakes hard to a stop at a random time.
name: emergency_brake
id: rawmpc/emergency-brake-v0
weather: sunny
config:
  weather: ${..weather}
  time_limit: 40.0
  route_length: 500.0
  vehicles_count: 12
  brake_deceleration: 8.0
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
