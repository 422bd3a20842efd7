# The paper's PPO: rollout batch 2048, lr 3e-4, clip 0.2, 10 epochs, gamma 0.99,
# separate actor and critic 2 x 64 ReLU, running observation normalisation.
defaults:
  - schema_ppo
  - _self_
preset: paper
