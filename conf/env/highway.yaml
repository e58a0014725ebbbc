# Highway cruise: dense four-lane traffic, a share of drivers cut in aggressively.
name: highway
id: rawmpc/highway-v0
weather: sunny  # sunny | rainy (rawmpc_lit.env.weather.WEATHER_PRESETS) or a mapping of Weather fields, or a list of them (each episode draws one)
config:
  weather: ${..weather}
  time_limit: 40.0
  route_length: 600.0
  lanes_count: 4
  vehicles_count: 20
  vehicles_density: 1.3
  aggressive_share: 0.3
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
