# Optuna search for the designed SMC's gains (reaching gain k, switching gain
# eta, boundary layer phi): minimise the RMS angle error of `hppo evaluate`
# balancing from near upright through a 5 N push, success first (each unit of
# failure rate costs 100 deg; a run that fails outright, or never balances,
# costs 1e6).
#   hppo tune hparams_search=smc_gains [plant=acrobot] [hparams_search.n_trials=60]
#   hppo tune resume=outputs/tune/<run> hparams_search.n_trials=80   # the same study, longer
# The best trial is in <run>/best.yaml, every trial in <run>/trials.csv.  The surface
# weights controller.Q are left out: the surface design rejects some diagonals (a trial
# that fails is only penalised), e.g. acrobot [1,1,10,1]; add a line such as
# `controller.Q: {choices: [[1,1,1,1],[1,10,10,10]]}` under params to search them.
defaults:
  - schema_search
  - _self_

command: evaluate
overrides:
  - controller=smc
  - task=balance
  - disturbance=impulse
  - episodes=10
  - plots=false
  - objective.metric=rms_angle_error_deg
  - objective.success_weight=100
  - objective.penalty=1e6
direction: minimize
n_trials: 40
study_name: smc_gains
sampler:
  seed: 0
params:
  controller.k: {low: 1.0, high: 100.0, log: true}
  controller.eta: {low: 0.0, high: 10.0}
  controller.phi: {low: 0.005, high: 1.0, log: true}
