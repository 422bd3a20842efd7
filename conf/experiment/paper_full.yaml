# @package _global_
# The full-size compare run: 100 evaluation episodes per cell and larger training budgets.
# Budgets in agent steps (SB3 timesteps), upper bounds: training stops once the mixed
# evaluation holds (stop_at). The acrobot's PPO acts every 0.1 s, so 1.5M steps are
# 7500 episodes of 20 s; the best evaluated model is kept because PPO can get worse.
experiment:
  name: paper_full
  seeds: 5
  episodes: 100
compare:
  cartpole:
    main:
      total_steps: 500000
      ppo_total_steps: 500000
      eval_every: 25000
  acrobot:
    main:
      total_steps: 1500000
      ppo_total_steps: 400000
      eval_every: 25000
