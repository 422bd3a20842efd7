# A trained PPO policy: model=<its folder (a train run, its best/, a checkpoint) or a file in
# it>. A pickled Stable-Baselines3 model.zip loads only with trust_model=true (see README).
defaults:
  - schema_ppo
  - _self_
