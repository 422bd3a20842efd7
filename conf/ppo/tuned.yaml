# Our tuned PPO (see hppo/rl/ppo.py for how it was found): gamma from a 2 s
# horizon at the plant's dt, minibatch 256, reward normalisation.
defaults:
  - schema_ppo
  - _self_
preset: tuned
