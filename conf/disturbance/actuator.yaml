defaults:
  - schema_actuator
  - _self_
