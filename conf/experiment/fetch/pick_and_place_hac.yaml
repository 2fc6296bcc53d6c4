# @package _global_
# FetchPickAndPlace, HAC with every level on DDPG+HER's PickAndPlace networks (3 x 512, batch 2048)
defaults:
  - override /task: FetchPickAndPlace
  - override /algo: hac
  - override /exploration: none
frames: 1000000
algo:
  hidden: 512
  layers: 3
  batch_size: 2048
eval:
  episodes: 50
  every: 10000
