# hppo train plant=... task=... controller=ppo|hybrid seed=... [ppo=paper|tuned]
defaults:
  - base
  - schema_train
  - plant: acrobot
  - task: swingup_balance
  - controller: hybrid
  - disturbance: none
  - experiment: default
  - ppo: tuned  # ppo=paper: the paper's settings
  - hparams_search: null  # Optuna presets: hparams_search=smc_gains | ppo_lr_width
  - _self_
hydra:
  job:
    name: train
seed: 0
