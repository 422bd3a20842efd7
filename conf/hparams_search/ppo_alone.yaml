# Optuna search for standalone PPO's hyperparameters (controller=ppo: PPO swings up and
# balances alone), so that the baseline the hybrid is compared with is PPO at its best,
# not PPO with the hybrid's settings. Each trial is `hppo train` with compare's training
# protocol given on the command line (robust training, the Kalman filter, the mixed
# evaluation best/ is chosen on); its score is the kept model's evaluation: success first
# (each unit of failure rate costs 10000), then its mean return (the acrobot's PPO holds
# nothing at these budgets, so its return is what ranks the trials). Every periodic
# evaluation is reported to the trial (the best so far): one below the median of the
# earlier trials' at that step is pruned. The study starts from RL-Zoo's tuned settings
# (rl-baselines3-zoo, hyperparams/ppo.yml: CartPole-v1 and Acrobot-v1) and hppo's `tuned`,
# then TPE draws. Tune on validation seeds (seed=100), never compare's (0-4):
#   hppo tune hparams_search=ppo_alone plant=cartpole seed=100 action_repeat=5 total_steps=300000 eval_every=25000
#   hppo tune hparams_search=ppo_alone plant=acrobot seed=100 action_repeat=10 total_steps=800000 eval_every=50000
# The chosen settings are conf/ppo/alone_<plant>.yaml (their header says which study).
defaults:
  - schema_search
  - _self_

command: train
overrides:
  - controller=ppo
  - ppo.vf_layers=\${ppo.pi_layers}  # the critic as wide as the actor
  - objective.metric=best_eval.eval/mean_return
  - objective.success_weight=-10000
  - objective.penalty=-1e9
direction: maximize
n_trials: 24
study_name: ppo_alone
sampler:
  seed: 0
pruner:
  n_startup_trials: 5
params:
  ppo.learning_rate: {low: 1.0e-5, high: 3.0e-3, log: true}
  ppo.rollout_batch: {choices: [512, 1024, 2048, 4096, 8192]}
  ppo.batch_size: {choices: [64, 128, 256, 512]}
  ppo.n_epochs: {choices: [4, 10, 20]}
  ppo.gamma: {choices: [0.95, 0.98, 0.99, 0.995, 0.999]}
  ppo.gae_lambda: {choices: [0.8, 0.9, 0.94, 0.95, 0.98]}
  ppo.clip_range: {choices: [0.1, 0.2, 0.3]}
  ppo.ent_coef: {choices: [0.0, 0.001, 0.01]}
  ppo.schedule: {choices: [constant, linear]}
  ppo.norm_reward: {choices: [true, false]}
  ppo.pi_layers: {choices: [[64, 64], [128, 128], [256, 256]]}
enqueue:
  # RL-Zoo CartPole-v1: 8 envs x 32 steps (here 16 envs: a rollout of 512), minibatch 256,
  # 20 epochs, lr and clip lin_0.001 / lin_0.2, gamma 0.98, GAE 0.8
  - {ppo.learning_rate: 1.0e-3, ppo.rollout_batch: 512, ppo.batch_size: 256, ppo.n_epochs: 20,
     ppo.gamma: 0.98, ppo.gae_lambda: 0.8, ppo.clip_range: 0.2, ppo.ent_coef: 0.0,
     ppo.schedule: linear, ppo.norm_reward: false, ppo.pi_layers: [64, 64]}
  # RL-Zoo Acrobot-v1: 16 envs x 256 steps, SB3's minibatch 64 and lr 3e-4, 4 epochs,
  # gamma 0.99, GAE 0.94, normalised observations and rewards
  - {ppo.learning_rate: 3.0e-4, ppo.rollout_batch: 4096, ppo.batch_size: 64, ppo.n_epochs: 4,
     ppo.gamma: 0.99, ppo.gae_lambda: 0.94, ppo.clip_range: 0.2, ppo.ent_coef: 0.0,
     ppo.schedule: constant, ppo.norm_reward: true, ppo.pi_layers: [64, 64]}
  # hppo's tuned (the hybrid's PPO): rollout 2048, minibatch 256, gamma max(0.99, 1 - dt / 2 s)
  # = 0.99 at both plants' PPO periods (0.05 s, 0.1 s)
  - {ppo.learning_rate: 3.0e-4, ppo.rollout_batch: 2048, ppo.batch_size: 256, ppo.n_epochs: 10,
     ppo.gamma: 0.99, ppo.gae_lambda: 0.95, ppo.clip_range: 0.2, ppo.ent_coef: 0.0, ppo.schedule: constant,
     ppo.norm_reward: true, ppo.pi_layers: [64, 64]}
