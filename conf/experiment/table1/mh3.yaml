# @package _global_
# Table 1, MH-3 row: 1M frames; H_s 10,000, T_s 200,000, M 20, phi_sim 0.9, phi_causal 0.6 (Table A.3)
defaults:
  - override /algo: ppo
  - override /task: MH-3
frames: 1000000
causal:
  M: 20
  phi_sim: 0.9
  phi_causal: 0.6
schedule:
  head_frames: 10000
  rebuild_every: 200000
