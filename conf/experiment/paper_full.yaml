# @package _global_
# The full-size compare run: 100 evaluation episodes per cell, full training budgets.
# Budgets in agent steps (SB3 timesteps). The acrobot's PPO acts every 0.1 s, so 400k
# steps are 2000 episodes of 20 s (the paper reports 800-1200 episodes to swing up);
# the best evaluated model is kept because PPO can get worse with more training.
experiment:
  name: paper_full
  seeds: 5
  episodes: 100
compare:
  cartpole:
    main:
      total_steps: 500000
      eval_every: 25000  # keep the best evaluated model (PPO can get worse)
  acrobot:
    main:
      total_steps: 400000
      eval_every: 25000
