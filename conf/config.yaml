# vacerl-train: the main job is VACERL on FL-4x4 at the paper's budget (5k frames, H_s 2k, T_s 2k, M 8).
defaults:
  - base_config
  - task: FL-4x4
  - algo: ppo
  - exploration: vacerl
  - causal: default
  - logger: csv
  - _self_
  - experiment: null   # e.g. experiment=table1/fl4x4 (conf/experiment/)
  - override hydra/job_logging: default

seed: 0
frames: 5000

hydra:
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${task.id}_${exploration.name}_s${seed}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${task.id}_${exploration.name}_s${seed}
  job:
    chdir: false
