# Sliding-mode control with a surface designed from the linearised plant.
defaults:
  - schema_smc
  - _self_
