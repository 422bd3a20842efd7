# hppo train plant=... task=... controller=ppo|hybrid seed=... [ppo=paper|tuned]
defaults:
  - base
  - schema_train
  - plant: acrobot
  - task: swingup_balance
  - controller: hybrid
  - disturbance: none
  - experiment: default
  - ppo: paper
  - _self_
hydra:
  job:
    name: train
seed: 0
