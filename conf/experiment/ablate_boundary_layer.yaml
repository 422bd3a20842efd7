# @package _global_
# Ablation: the designed SMC's boundary layer phi (sat(s/phi)): a thin layer
# chatters (see tv_u_per_s), a thick one balances loosely (rms_angle_error_deg).
# Standalone SMC balancing from near upright under sensor noise, where
# chattering shows.  The same for the balancer inside the energy or hybrid
# controller: experiment=ablate_balancer_phi.
#   hppo evaluate -m experiment=ablate_boundary_layer [plant=acrobot]
defaults:
  - override /controller: smc
  - override /task: balance
  - override /disturbance: sensor_noise

experiment:
  name: ablate_boundary_layer

hydra:
  sweeper:
    params:
      controller.phi: 0.01,0.03,0.1,0.3,1.0
