# PPO for the Gym balance task (cart-pole, gymnasium preset, discrete): few episodes to
# converge. Rollout 128 (use experiment.n_envs=4), 20 epochs of 64, lr 1e-3 and clip
# decaying linearly over total_steps (50k), gamma 0.99, GAE 0.95, target_kl 0.02.
# How it was found: hppo/rl/ppo.py.
defaults:
  - schema_ppo
  - _self_
preset: balance
