# Sliding-mode control exactly as printed in the paper (expected to fail on the acrobot).
defaults:
  - schema_smc
  - _self_
variant: paper
