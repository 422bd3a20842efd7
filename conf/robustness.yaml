# hppo robustness [plant=acrobot plant.preset=realaigym] controller=... [model=<run>] [estimator=...]
# RealAIGym's acrobot robustness protocol (v2), re-implemented: six categories x 21 levels,
# success = the final state near upright; -m controller=energy,hybrid compares controllers.
defaults:
  - base
  - schema_robustness
  - plant: acrobot
  - controller: energy
  - estimator: kalman  # estimator=none: controllers see raw measurements
  - _self_
hydra:
  job:
    name: robustness
plant:  # the chosen plant at the protocol's own parameters (RealAIGym's acrobot)
  preset: realaigym
