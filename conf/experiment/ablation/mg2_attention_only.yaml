# @package _global_
# Ablation on MG-2: the attention bonus of Phase 1 alone, without Phase 2's graph (ATTENTION), the MG-2 row's settings
defaults:
  - override /algo: ppo
  - override /task: MG-2
  - override /exploration: attention
frames: 2000000
causal:
  M: 70
schedule:
  head_frames: 300000
  rebuild_every: 300000
