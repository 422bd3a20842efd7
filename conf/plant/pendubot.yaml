# Pendubot: the acrobot's two links with the torque on the shoulder (RealAIGym's pendubot).
# `preset` picks the parameters (realaigym, the schema's default | paper); any field set
# here or on the command line (plant.link_mass_2=0.7) overrides it.
defaults:
  - schema_pendubot
  - _self_
