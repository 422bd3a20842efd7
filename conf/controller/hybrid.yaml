defaults:
  - schema_hybrid
  - _self_
