# @package _global_
# Table 1, MG-1 row: 500k frames; H_s 2,000, T_s 50,000, M 20 (Table A.4)
defaults:
  - override /algo: ppo
  - override /task: MG-1
frames: 500000
causal:
  M: 20
schedule:
  head_frames: 2000
  rebuild_every: 50000
