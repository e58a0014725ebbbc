# A lane closed by a row of barriers ahead (usually the ego's): detour around it.
name: construction_zone
id: rawmpc/construction-zone-v0
weather: sunny
config:
  weather: ${..weather}
  time_limit: 40.0
  route_length: 400.0
  vehicles_count: 12
  zone_length: 40.0
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
