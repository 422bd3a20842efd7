# hppo compare [plant=cartpole|acrobot] [seeds=N] [experiment=paper_full]
# The quick default (experiment=default) trains small budgets; paper_full is the full run.
defaults:
  - base
  - schema_compare
  - _self_  # before the experiment, so experiment=paper_full overrides the budgets below
  - plant: null
  - experiment: default
  - logger: tensorboard  # logger=mlflow: also track the run in MLflow
hydra:
  job:
    name: compare
seeds: ${experiment.seeds}
episodes: ${experiment.episodes}
compare:
  cartpole:
    # every learner gets the same budget (total_steps, an upper bound: training stops once
    # the mixed evaluation holds); the report states each budget and how each run ended
    convergence:  # the paper's Gym setup for the convergence row
      preset: gymnasium
      task: balance
      action: discrete
      total_steps: 50000  # ppo=balance's learning rate decays to 0 over this budget
      ppo: balance
      n_envs: 4  # ppo=balance: rollouts of 4 x 32 steps
      estimator: none  # the Gym task as the paper ran it: the state, undisturbed
      disturbance: none
    main:
      preset: paper
      task: swingup_balance
      action: continuous
      total_steps: 300000  # an upper bound: training stops once every scenario holds
      eval_every: 25000  # keep the best evaluated model (PPO can get worse)
      # the worst evaluation scenario >= 0.92, not the mix >= 0.95: on validation seeds
      # 108-119 10 of 12 hybrids held every scenario on fresh episodes against 8 of 12
      stop_metric: eval/min_success_rate
      stop_at: 0.92
      action_repeat: 5
      ppo: tuned
  acrobot:
    # the paper preset's acrobot is weakly actuated (10 N m): its balancers catch
    # about +-2 deg, so the balance-only controllers start within +-0.01 rad (its push,
    # the acrobot's default impulse, is 0.2 N m x 0.1 s: 0.5 N m already defeats LQR and SMC)
    balance_spread: 0.01
    main:
      preset: paper
      task: swingup_balance
      action: continuous
      total_steps: 800000  # an upper bound: training stops at mixed success >= 0.95
      eval_every: 50000
      action_repeat: 10
      ppo: tuned
