# @package _global_
# Ablation: which rule hands over to the balancer — a verticality bar (paper,
# latched at 0.9), the same bar with hysteresis (0.95 in, 0.8 out) or the LQR
# level set e'Pe < c (ours, the default).
#   hppo evaluate -m experiment=ablate_switch_rule [controller=hybrid model=<train run>]
defaults:
  - override /controller: energy
  - override /task: swingup_balance

experiment:
  name: ablate_switch_rule

hydra:
  sweeper:
    params:
      controller.switch.kind: verticality,hysteresis,levelset
