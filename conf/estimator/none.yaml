# No estimator: controllers see the measurements (every channel, with the sensor's noise).
defaults:
  - schema_none
  - _self_
