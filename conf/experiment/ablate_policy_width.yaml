# @package _global_
# Ablation: PPO hidden-layer width 32 / 64 (paper) / 128, two layers, the
# critic as wide as the actor, three seeds each.
#   hppo train -m experiment=ablate_policy_width [controller=ppo] [total_steps=...]
#   hppo report outputs/multirun/train/<timestamp>
# The critic follows the swept actor through the override
# `ppo.vf_layers=${ppo.pi_layers}`, resolved in each job.  Its `${` is escaped
# 7 times because Hydra resolves sweeper params three times before a job sees
# them (tests/cli/test_sweeps.py runs this sweep to catch a change of that).
experiment:
  name: ablate_policy_width

hydra:
  sweeper:
    params:
      ppo.pi_layers: "[32,32],[64,64],[128,128]"
      ppo.vf_layers: \\\\\\\${ppo.pi_layers}
      seed: 0,1,2
