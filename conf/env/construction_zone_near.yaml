# The construction zone with its barriers 40-80 m ahead instead of 80-160 m (under 3.5 s at the
# start speed): a training scenario, so that more of the interaction's episodes meet them.
name: construction_zone_near
id: rawmpc/construction-zone-v0
weather: sunny
config:
  weather: ${..weather}
  time_limit: 40.0
  route_length: 400.0
  vehicles_count: 12
  zone_length: 40.0
  zone_distance: [40.0, 80.0]
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
