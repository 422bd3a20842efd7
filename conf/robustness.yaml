# hppo robustness [plant=acrobot plant.preset=realaigym] controller=... [model=<run>] [estimator=...]
# RealAIGym's robustness protocol (v2), re-implemented: six categories x 21 levels, success =
# the final state near upright, scored by the board's rule; then the RealAI performance score.
# protocol.split=validation: other levels and seeds, to choose on; -m controller=energy,hybrid
# compares controllers.
defaults:
  - base
  - schema_robustness
  - plant: acrobot
  - controller: energy
  - estimator: none  # the board's: raw measurements; estimator=kalman: a filter designed once
  - _self_
hydra:
  job:
    name: robustness
plant:  # the chosen plant at the protocol's own parameters (RealAIGym's acrobot)
  preset: realaigym
