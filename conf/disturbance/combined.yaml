# Several at once: a push, sensor noise and a 10 % parameter mismatch.
defaults:
  - schema_combined
  - _self_
impulse: {}
sensor_noise: {}
param_mismatch: {}
