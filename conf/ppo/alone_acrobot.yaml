# Standalone PPO on the acrobot swing-up (controller=ppo), from an Optuna study of PPO
# alone (hparams_search=ppo_alone): 24 trials on validation seed 100 under compare's
# acrobot training protocol (paper preset, swingup_balance, action_repeat 10, robust
# training, Kalman filter, mixed evaluation every 50k steps, budget 800k):
#   hppo tune hparams_search=ppo_alone plant=acrobot seed=100 action_repeat=10 total_steps=800000 eval_every=50000
# Its best trial (3) is this file; hppo compare trains its PPO-alone rows with it. No trial
# held the acrobot (success 0 in every scenario): the trials are ranked by mean return.
defaults:
  - schema_ppo
  - _self_
preset: tuned
rollout_batch: 512
batch_size: 256
n_epochs: 4
learning_rate: 2.2881e-4
gamma: 0.95
gae_lambda: 0.94
clip_range: 0.1
ent_coef: 0.001
schedule: constant
norm_reward: true
pi_layers: [256, 256]
vf_layers: [256, 256]
