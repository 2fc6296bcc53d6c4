# @package _global_
# Ablation on MG-2: Phase 1's attention as the bonus, r = alpha * a_s(o, a), without Phase 2's graph and without
# the count term that the ATTENTION baseline adds (the paper's "causal structure discovery contribution"); the MG-2
# row's settings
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
exploration:
  count_term: false
