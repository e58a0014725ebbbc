# Unsignalised four-way crossing; the ego comes from the minor road and must give way.
name: intersection
id: rawmpc/intersection-v0
weather: sunny
config:
  weather: ${..weather}
  time_limit: 25.0
  destination: o1
  observation: {rows: 64, cols: 64, resolution: 1.0, ahead: 40.0, velocity_channels: true}
