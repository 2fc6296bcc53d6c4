# @package _global_
# Ablation on MG-2: VACERL without the count term of Eq. 6 (r_causal alone), the MG-2 row's settings otherwise
defaults:
  - override /algo: ppo
  - override /task: MG-2
  - override /exploration: vacerl
frames: 2000000
causal:
  M: 70
schedule:
  head_frames: 300000
  rebuild_every: 300000
exploration:
  count_term: false
