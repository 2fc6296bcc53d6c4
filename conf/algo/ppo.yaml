# stable-baselines3 PPO defaults, entropy 0.001 (the paper's backbone)
name: ppo
num_envs: 1
n_steps: 2048
batch_size: 64
n_epochs: 10
lr: 3.0e-4
gamma: 0.99
gae_lambda: 0.95
clip_range: 0.2
ent_coef: 0.001
vf_coef: 0.5
max_grad_norm: 0.5
normalize_advantage: true
hidden: 64
