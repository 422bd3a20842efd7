# hppo evaluate plant=... task=... controller=... disturbance=... episodes=N seed=S
defaults:
  - base
  - schema_evaluate
  - plant: cartpole
  - task: swingup_balance
  - controller: energy
  - disturbance: none
  - experiment: default
  - _self_
hydra:
  job:
    name: evaluate
seed: 0
