defaults:
  - schema_param_mismatch
  - _self_
