# @package _global_
# FetchReach, DDPG+HER (rl-baselines3-zoo's FetchReach entry: the algo=ddpg_her defaults); 50 test
# episodes every 10 training episodes
defaults:
  - override /task: FetchReach
  - override /algo: ddpg_her
  - override /exploration: none
frames: 20000
eval:
  episodes: 50
  every: 1000
