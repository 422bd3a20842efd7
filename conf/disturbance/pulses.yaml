defaults:
  - schema_pulses
  - _self_
