# @package _global_
# The full-size compare run: 100 evaluation episodes per cell, full training budgets.
experiment:
  name: paper_full
  seeds: 5
  episodes: 100
compare:
  cartpole:
    convergence:
      total_steps: 100000
    main:
      total_steps: 500000
      eval_every: 25000  # keep the best evaluated model (PPO can get worse)
  acrobot:
    main:
      total_steps: 1500000
      eval_every: 50000
