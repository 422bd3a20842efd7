# @package _global_
# Optuna search for the designed SMC's gains (reaching gain k, switching gain
# eta, boundary layer phi): minimise the RMS angle error of
# `hppo evaluate` balancing from near upright through a 5 N push, success
# first (each unit of failure rate costs 100 deg; a run that fails outright,
# or never balances, costs 1e6).
#   hppo evaluate -m hparams_search=smc_gains [plant=acrobot] [hydra.sweeper.n_trials=60]
#   hppo evaluate -m hparams_search=smc_gains hydra.sweeper.storage=sqlite:///smc_gains.db
#   hppo report outputs/multirun/evaluate/<timestamp>
# The best trial is in <sweep>/optimization_results.yaml.  The surface weights
# controller.Q are left out: the surface design rejects some diagonals (a trial
# that fails is only penalised), e.g. acrobot [1,1,10,1]; add a line such as
# `controller.Q: choice([1,1,1,1],[1,10,10,10])` below to search them.
defaults:
  - override /controller: smc
  - override /task: balance
  - override /disturbance: impulse
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

objective:
  metric: rms_angle_error_deg
  success_weight: 100.0
  penalty: 1.0e6

episodes: 10
plots: false

hydra:
  sweeper:
    direction: minimize
    study_name: smc_gains
    storage: null
    n_trials: 40
    n_jobs: 2
    sampler:
      seed: 0
    params:
      controller.k: tag(log, interval(1.0, 100.0))
      controller.eta: interval(0.0, 10.0)
      controller.phi: tag(log, interval(0.005, 1.0))
