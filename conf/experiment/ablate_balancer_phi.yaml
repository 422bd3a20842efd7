# @package _global_
# Ablation: the boundary layer phi of the balancing SMC inside a switching
# controller (energy swing-up by default, or the hybrid), from hanging.
#   hppo evaluate -m experiment=ablate_balancer_phi [controller=hybrid model=<train run>]
defaults:
  - override /controller: energy
  - override /task: swingup_balance

experiment:
  name: ablate_balancer_phi

controller:
  balancer:
    name: smc
    variant: designed

hydra:
  sweeper:
    params:
      controller.balancer.phi: 0.01,0.03,0.1,0.3,1.0
