# VACERL with Eq. 5-6 as written: every visit pays r_causal / sqrt(n), no bound per episode, nothing before a tree
defaults:
  - vacerl
  - _self_
scale: 1.0
once_per_episode: false
episode_cap: null
pre_tree: none
