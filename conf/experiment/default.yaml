# Quick sizes for a laptop.
defaults:
  - schema_experiment
  - _self_
name: default
