defaults:
  - schema_impulse
  - _self_
