# Energy swing-up, a balancer (designed SMC) and a level-set switch. Unset gains (gains: {})
# take AcrobotEnergySwingUp's per-preset defaults (hppo/controllers/energy.py,
# ACROBOT_PRESET_DEFAULTS: realaigym has its own), the level c its per-preset default.
defaults:
  - schema_energy
  - _self_
