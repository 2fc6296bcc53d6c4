# vacerl-train: the main job is VACERL on FL-4x4 with short PPO rollouts (algo=ppo_small), 10k frames,
# H_s 2k, T_s 4k, M 8 (docs/design.md, "The main job"); the paper's setting is experiment=table1/fl4x4.
# Every group's schema and defaults are the dataclasses of vacerl_rl/config.py; files here hold only
# what differs from them.
defaults:
  - base_config
  - task: FL-4x4
  - algo: ppo_small
  - exploration: vacerl
  - causal: default
  - schedule: default
  - logger: csv
  - _self_
  - experiment: null   # e.g. experiment=table1/fl4x4 (conf/experiment/)
  - override hydra/job_logging: default


hydra:
  run:  # resume=<run dir> continues in that directory
    dir: ${vacerl_run_dir:${resume},outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}_${task.id}_${exploration.name}_s${seed}}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}_${task.id}_${exploration.name}_s${seed}
  output_subdir: ${vacerl_hydra_subdir:${resume}}  # a resume keeps the run's own .hydra/
  job:
    chdir: false
