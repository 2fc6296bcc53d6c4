# @package _global_
# FetchReach, HAC: three levels, H 5, every level with DDPG+HER's networks and learning settings;
# 50 test episodes every 2,000 frames
defaults:
  - override /task: FetchReach
  - override /algo: hac
  - override /exploration: none
frames: 200000
eval:
  episodes: 50
  every: 2000
