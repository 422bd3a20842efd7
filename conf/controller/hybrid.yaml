# PPO swings up, the designed SMC holds; model=<trained hybrid run>.
defaults:
  - schema_hybrid
  - _self_
balancer:
  name: smc
  variant: designed
switch:
  kind: levelset
