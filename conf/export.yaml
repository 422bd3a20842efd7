# hppo export model=<train run>[/best] [format=onnx]   (or a classical controller=lqr|smc)
# writes policy.onnx, controller.json and README.md: run them with hppo.deploy
defaults:
  - base
  - schema_export
  - plant: acrobot
  - controller: lqr
  - estimator: kalman
  - _self_
hydra:
  job:
    name: export
