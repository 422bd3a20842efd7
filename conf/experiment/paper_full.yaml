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
  acrobot:
    main:
      total_steps: 1000000
