# @package _global_
# Table 1, 4x4FL row: 5k frames; VACERL / causal baselines: H_s 2,000, T_s 2,000, M 8 (Table A.2)
defaults:
  - override /algo: ppo
  - override /task: FL-4x4
frames: 5000
causal:
  M: 8
schedule:
  head_frames: 2000
  rebuild_every: 2000
