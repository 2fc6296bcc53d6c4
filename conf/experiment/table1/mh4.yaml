# @package _global_
# Table 1, MH-4 row: 5M frames; H_s 10,000, T_s 500,000, M 20, phi_sim 0.9, phi_causal 0.6 (Table A.3)
defaults:
  - override /algo: ppo
  - override /task: MH-4
frames: 5000000
causal:
  M: 20
  phi_sim: 0.9
  phi_causal: 0.6
schedule:
  head_frames: 10000
  rebuild_every: 500000
