# hppo linearize plant=... [plant.preset=...]
defaults:
  - base
  - schema_linearize
  - plant: cartpole
  - _self_
hydra:
  job:
    name: linearize
