# Domain randomisation for training on the swing-up tasks: in every episode at once, a
# random start (random_init), masses and lengths off by up to 10 % with joint friction
# (param_mismatch) and encoder-level sensor noise (sensor_noise), all at their defaults.
# (Its random_init spreads are for swing-up starts; on task=balance they push most
# starts past the angle limit.)
defaults:
  - schema_combined
  - _self_
random_init: {}
param_mismatch: {}
sensor_noise: {}
