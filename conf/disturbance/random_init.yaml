defaults:
  - schema_random_init
  - _self_
