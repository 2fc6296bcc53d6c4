# @package _global_
# Fig. 2's MG-2 with a vector observation: the MG-2 row's settings on MG-2-vec; add task.noisy_tv=true for the TV
defaults:
  - override /algo: ppo
  - override /task: MG-2-vec
frames: 2000000
causal:
  M: 70
schedule:
  head_frames: 300000
  rebuild_every: 300000
