# Cart-pole. `preset` picks the parameters (paper | gymnasium); any field set
# here or on the command line (plant.pole_mass=0.2) overrides the preset.
defaults:
  - schema_cartpole
  - _self_
preset: paper
