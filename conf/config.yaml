# vacerl-train: the main job is VACERL on FL-4x4 at the paper's budget.
defaults:
  - base_config
  - task: FL-4x4
  - algo: ppo
  - exploration: none
  - causal: default
  - logger: csv
  - _self_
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
