# @package _global_
# Optuna search for PPO's learning rate and hidden width (two layers, the
# critic as wide as the actor): maximise the mean return of the final
# deterministic evaluation of `hppo train` (a run that fails scores -1e9).
#   hppo train -m hparams_search=ppo_lr_width [plant=cartpole controller=ppo] [total_steps=...]
#   hppo train -m hparams_search=ppo_lr_width hydra/launcher=joblib      # 2 trials at once
#   hppo report outputs/multirun/train/<timestamp>
defaults:
  - override /hydra/sweeper: optuna
  - override /hydra/sweeper/sampler: tpe

objective:
  metric: last_eval.eval/mean_return
  penalty: -1.0e9

ppo:
  # the critic as wide as the actor; pi_layers is set here too (the paper's
  # 64, 64 until the sweep sets it) because OmegaConf resolves the
  # interpolation within this file while merging it
  pi_layers: [64, 64]
  vf_layers: ${ppo.pi_layers}

progress: false

hydra:
  sweeper:
    direction: maximize
    study_name: ppo_lr_width
    storage: null
    n_trials: 20
    n_jobs: 2
    sampler:
      seed: 0
    params:
      ppo.learning_rate: tag(log, interval(1.0e-5, 3.0e-3))
      ppo.pi_layers: choice([32,32],[64,64],[128,128],[256,256])
