# @package _global_
# FetchPickAndPlace, VACERL-HAC at the paper's 50%: the graph rebuilt every 10,000 episodes (the
# paper's text), M 20, phi_sim 0.9, phi_causal 0.6
defaults:
  - override /task: FetchPickAndPlace
  - override /algo: hac
  - override /exploration: vacerl
frames: 1000000
algo:
  hidden: 512
  layers: 3
  batch_size: 2048
exploration:
  subgoal_fraction: 0.5
causal:
  M: 20
  phi_sim: 0.9
  phi_causal: 0.6
schedule:
  unit: episodes
  head_frames: 10000
  rebuild_every: 10000
eval:
  episodes: 50
  every: 10000
