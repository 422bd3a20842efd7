# @package _global_
# Ablation: the hybrid's hand-over reward shaping on and off, three seeds each.
#   hppo train -m experiment=ablate_shaping [plant=cartpole] [total_steps=...]
#   hppo report outputs/multirun/train/<timestamp>
# `hppo report` draws the learning curves (mean and 95 % CI band over seeds)
# per shaping setting.
defaults:
  - override /controller: hybrid

experiment:
  name: ablate_shaping

hydra:
  sweeper:
    params:
      shaping: true,false
      seed: 0,1,2
