# PPO tuned for small budgets (FrozenLake at 5k-35k frames): shorter rollouts
defaults:
  - ppo
  - _self_
n_steps: 256
