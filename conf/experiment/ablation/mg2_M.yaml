# @package _global_
# Ablation on MG-2: the number of nodes M (the MG-2 row's settings otherwise); run with -m:
#   vacerl-train -m experiment=ablation/mg2_M seed=0,1,2
defaults:
  - override /algo: ppo
  - override /task: MG-2
  - override /exploration: vacerl
frames: 2000000
schedule:
  head_frames: 300000
  rebuild_every: 300000
hydra:
  sweeper:
    params:
      causal.M: 20,40,70,100
