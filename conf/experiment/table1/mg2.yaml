# @package _global_
# Table 1, MG-2 row: 2M frames; H_s 300,000, T_s 300,000, M 70 (Table A.4); add task.noisy_tv=true for Fig. 2
defaults:
  - override /algo: ppo
  - override /task: MG-2
frames: 2000000
causal:
  M: 70
schedule:
  head_frames: 300000
  rebuild_every: 300000
