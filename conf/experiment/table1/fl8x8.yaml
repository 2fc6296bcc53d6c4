# @package _global_
# Table 1, 8x8FL row: 35k frames; H_s 15,000, T_s 8,000, M 16 (Table A.2)
defaults:
  - override /algo: ppo
  - override /task: FL-8x8
frames: 35000
causal:
  M: 16
schedule:
  head_frames: 15000
  rebuild_every: 8000
