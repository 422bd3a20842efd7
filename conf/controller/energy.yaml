# Energy-shaping swing-up (Astrom-Furuta / Spong), then the designed SMC once
# the state enters the LQR level set e'Pe < c.
defaults:
  - schema_energy
  - _self_
balancer:
  name: smc
  variant: designed
switch:
  kind: levelset
