# hppo evaluate plant=... task=... controller=... disturbance=... episodes=N seed=S
defaults:
  - base
  - schema_evaluate
  - plant: cartpole
  - task: swingup_balance
  - controller: energy
  - disturbance: none
  - estimator: kalman  # estimator=none: controllers see raw measurements
  - experiment: default
  - logger: tensorboard  # logger=mlflow: also track the run in MLflow
  - _self_
hydra:
  job:
    name: evaluate
