# Domain randomisation for training on the swing-up tasks: in every episode at once, a
# random start (random_init), masses and lengths off by up to 10 % with joint friction
# (param_mismatch) and encoder-level sensor noise (sensor_noise), all at their defaults.
# preset_parts: plus what the plant's preset adds (ROBUST_PRESET_PARTS in
# hppo/disturbances/combined.py; acrobot realaigym: the kinds of disturbance of RealAIGym's
# robustness protocol, each episode at its own level; the other presets: nothing). The
# components that ran are in the run's model_meta.json ("disturbance").
# (Its random_init spreads are for swing-up starts; on task=balance they push most
# starts past the angle limit.)
defaults:
  - schema_combined
  - _self_
preset_parts: true
random_init: {}
param_mismatch: {}
sensor_noise: {}
