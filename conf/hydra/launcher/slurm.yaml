# submitit on a SLURM cluster: vacerl-train -m hydra/launcher=slurm seed=0,1,2,3,4
defaults:
  - submitit_slurm
timeout_min: 240
cpus_per_task: 4
mem_gb: 16
tasks_per_node: 1
nodes: 1
