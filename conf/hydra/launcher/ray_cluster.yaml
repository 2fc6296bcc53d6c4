# Ray launcher (pip install .[ray-launcher]): vacerl-train -m hydra/launcher=ray_cluster seed=0,1,2
defaults:
  - ray
ray:
  init:
    address: null
  remote:
    num_cpus: 1
