defaults:
  - schema_sensor_noise
  - _self_
