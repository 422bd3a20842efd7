# A trained Stable-Baselines3 PPO policy: model=<path to .zip or run folder>.
defaults:
  - schema_ppo
  - _self_
