# paper Table A.1 defaults; M, head_frames (H_s) and rebuild_every (T_s) are per task (experiment/)
M: 8
head_frames: 2000
rebuild_every: 2000
phi_sim: 0.9
phi_causal: 0.7
alpha: 0.001
T: 10
F_s: 600
Q_s: 600
lr_tf: 1.0e-3
lr_delta: 5.0e-3
lr_eta: 5.0e-3
# project decisions (README "Decisions"); every other key of vacerl_rl/config.py:CausalConfig
# keeps its schema default
bonus_scale: 1.0       # factor on r+ (1: Eq. 5-6 as written)
once_per_episode: false  # true: a node pays on its first visit in an episode only
min_support: 2         # a crucial step must occur in this many episodes
attention_source: decoder
