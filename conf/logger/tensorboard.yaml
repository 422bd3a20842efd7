# The default: a run's folder is its record (hppo train logs to TensorBoard in tensorboard/).
defaults:
  - schema_tensorboard
  - _self_
