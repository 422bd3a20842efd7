# hppo train plant=... task=... controller=ppo|hybrid seed=... [ppo=paper|tuned]
# The budget, the evaluation and the stop rule are the schema's defaults (TrainConfig in
# hppo/config/commands.py); this file chooses the groups.
defaults:
  - base
  - schema_train
  - plant: acrobot
  - task: swingup_balance
  - controller: hybrid
  - disturbance: robust  # train over random starts, parameter errors and sensor noise
  - estimator: kalman  # estimator=none: controllers see raw measurements
  - experiment: default
  - ppo: tuned  # ppo=paper: the paper's settings
  - logger: tensorboard  # logger=mlflow: also track the run in MLflow
  - _self_
hydra:
  job:
    name: train
