# @package _global_
# FetchPickAndPlace, DDPG+HER with rl-baselines3-zoo's Push / PickAndPlace entry: 3 x 512, batch
# 2048, 1M frames
defaults:
  - override /task: FetchPickAndPlace
  - override /algo: ddpg_her
  - override /exploration: none
frames: 1000000
algo:
  hidden: 512
  layers: 3
  batch_size: 2048
eval:
  episodes: 50
  every: 10000
