# @package _global_
# Table 1, MH-1 row: 5k frames; H_s 500, T_s 2,000, M 20, phi_sim 0.9, phi_causal 0.6 (Table A.3)
defaults:
  - override /algo: ppo
  - override /task: MH-1
frames: 5000
causal:
  M: 20
  phi_sim: 0.9
  phi_causal: 0.6
schedule:
  head_frames: 500
  rebuild_every: 2000
