# @package _global_
# FetchReach, VACERL-HAC: HAC whose upper levels draw exploration.subgoal_fraction (0.5; the paper
# also runs 0.7) of their random subgoals from the causal tree (Eq. 7). The graph is rebuilt every
# 2,000 episodes, the head phase collected by HAC itself (H_s = T_s); M 20, phi_sim 0.9,
# phi_causal 0.6 (paper, robotic-environment table)
defaults:
  - override /task: FetchReach
  - override /algo: hac
  - override /exploration: vacerl
frames: 200000
exploration:
  subgoal_fraction: 0.5
causal:
  M: 20
  phi_sim: 0.9
  phi_causal: 0.6
schedule:
  unit: episodes
  head_frames: 2000
  rebuild_every: 2000
eval:
  episodes: 50
  every: 2000
