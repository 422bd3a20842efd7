defaults:
  - schema_energy
  - _self_
