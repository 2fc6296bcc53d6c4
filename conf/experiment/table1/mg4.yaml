# @package _global_
# Table 1, MG-4 row: 50M frames; H_s 1,000,000, T_s 10,000,000, M 110, phi_sim 0.9 (Table A.4)
defaults:
  - override /algo: ppo
  - override /task: MG-4
frames: 50000000
causal:
  M: 110
  phi_sim: 0.9
schedule:
  head_frames: 1000000
  rebuild_every: 10000000
