defaults:
  - schema_true_params
  - _self_
