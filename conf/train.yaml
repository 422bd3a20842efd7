# hppo train plant=... task=... controller=ppo|hybrid seed=... [ppo=paper|tuned]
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
  - hparams_search: null  # Optuna presets: hparams_search=smc_gains | ppo_lr_width
  - _self_
hydra:
  job:
    name: train
seed: 0
# train until the policy holds, within a budget: keep the best model on a mixed
# evaluation every eval_every steps and stop once its success rate reaches stop_at
total_steps: 1500000  # an upper bound, chosen on validation seeds: benchmarks/train_defaults.py
eval_every: 50000
eval_scenarios: [none, random_init, param_mismatch, sensor_noise]
eval_episodes: 25  # per scenario
stop_metric: eval/success_rate
stop_at: 0.95
