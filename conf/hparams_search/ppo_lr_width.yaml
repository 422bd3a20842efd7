# Optuna search for PPO's learning rate and hidden width (two layers, the
# critic as wide as the actor): maximise the mean return of the final
# deterministic evaluation of `hppo train` (a run that fails scores -1e9).
# Every periodic evaluation during training (eval_every) is reported to the
# trial: one below the median of the earlier trials' at that step stops it
# (pruned; hparams_search.pruner.name=none trains every trial to its end).
#   hppo tune hparams_search=ppo_lr_width [plant=cartpole controller=ppo] [total_steps=...]
#   hppo tune resume=outputs/tune/<run> hparams_search.n_trials=40   # the same study, longer
defaults:
  - schema_search
  - _self_

command: train
overrides:
  # the critic follows the actor's searched width (the escaped interpolation is
  # resolved in each trial's train config)
  - ppo.vf_layers=\${ppo.pi_layers}
  - objective.metric=last_eval.eval/mean_return
  - objective.penalty=-1e9
direction: maximize
study_name: ppo_lr_width
sampler:
  seed: 0
params:
  ppo.learning_rate: {low: 1.0e-5, high: 3.0e-3, log: true}
  ppo.pi_layers: {choices: [[32, 32], [64, 64], [128, 128], [256, 256]]}
