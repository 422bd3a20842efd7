# @package _global_
# The full-size compare run: 100 evaluation episodes per cell, and every learner trained
# until its evaluation curve plateaus: no stop at a bar, an evaluation every 25k agent steps
# (SB3 timesteps), and training ends once 8 evaluations in a row have not raised the best
# mixed success rate by 0.01 (plateau_evals; the acrobot's: its mean return by 10), or at
# the budget, the same for every learner of a plant (an upper bound; the report says how
# each run ended). The acrobot's PPO acts
# every 0.1 s, so 4M steps are 20000 episodes of 20 s; the best evaluated model is kept
# because PPO can get worse.
experiment:
  name: paper_full
  seeds: 5
  episodes: 100
compare:
  cartpole:
    main:
      total_steps: 2000000
      eval_every: 25000
      stop_at: null
      plateau_evals: 8
  acrobot:
    main:
      total_steps: 4000000
      eval_every: 25000
      stop_at: null
      plateau_evals: 8
      # on the mean return, not the success rate: standalone PPO holds nothing at these
      # budgets, so its success is flat at 0 while its return (and verticality) still rise;
      # a plateau is 8 evaluations without a gain of 10 in the return (of about -200 to -2000)
      plateau_metric: eval/mean_return
      plateau_delta: 10.0
