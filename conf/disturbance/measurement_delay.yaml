defaults:
  - schema_measurement_delay
  - _self_
