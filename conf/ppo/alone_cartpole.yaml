# Standalone PPO on the cart-pole swing-up (controller=ppo), from an Optuna study of
# PPO alone (hparams_search=ppo_alone): 24 trials on validation seed 100 under compare's
# cart-pole training protocol (paper preset, swingup_balance, action_repeat 5, robust
# training, Kalman filter, mixed evaluation every 25k steps, budget 300k):
#   hppo tune hparams_search=ppo_alone plant=cartpole seed=100 action_repeat=5 total_steps=300000 eval_every=25000
# Its best trial (4) is this file; hppo compare trains its PPO-alone rows with it.
defaults:
  - schema_ppo
  - _self_
preset: tuned
rollout_batch: 1024
batch_size: 64
n_epochs: 20
learning_rate: 3.2827e-4
gamma: 0.995
gae_lambda: 0.94
clip_range: 0.1
ent_coef: 0.0
schedule: linear
norm_reward: false
pi_layers: [128, 128]
vf_layers: [128, 128]
