# @package _global_
# Ablation: the verticality bar at which the balancer takes over (paper: 0.9).
#   hppo evaluate -m experiment=ablate_switch_threshold
#   hppo evaluate -m experiment=ablate_switch_threshold controller=hybrid model=<train run>
# The default controller is the energy swing-up (no trained model needed); the
# hybrid has the same `switch` node, so `controller=hybrid model=...` sweeps it
# instead.  `hppo report <sweep folder>` plots every metric against the threshold.
defaults:
  - override /controller: energy
  - override /task: swingup_balance

experiment:
  name: ablate_switch_threshold

controller:
  switch:
    kind: verticality

hydra:
  sweeper:
    params:
      controller.switch.threshold: 0.8,0.85,0.9,0.95,0.98
