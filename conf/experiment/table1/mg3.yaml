# @package _global_
# Table 1, MG-3 row: 30M frames; H_s 800,000, T_s 1,000,000, M 110, phi_sim 0.9 (Table A.4)
defaults:
  - override /algo: ppo
  - override /task: MG-3
frames: 30000000
causal:
  M: 110
  phi_sim: 0.9
schedule:
  head_frames: 800000
  rebuild_every: 1000000
