# Acrobot. `preset` picks the parameters (paper | gymnasium | spong1994 |
# realaigym); any field set here or on the command line (plant.link_mass_2=1.2)
# overrides it.
defaults:
  - schema_acrobot
  - _self_
preset: paper
