defaults:
  - schema_none
  - _self_
