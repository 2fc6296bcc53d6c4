# @package _global_
# Tune VACERL's reward constants on the fl8x8 row (its Table 1 settings) with Optuna (pip install hydra-optuna-sweeper):
#   vacerl-train -m experiment=tune/reward_fl8x8
# Each trial is one run; its objective is the final evaluation success (vacerl-train's return value).
defaults:
  - /experiment/table1/fl8x8
  - override /exploration: vacerl
  - override /hydra/sweeper: optuna
hydra:
  sweeper:
    direction: maximize
    study_name: vacerl_reward_fl8x8
    n_trials: 20
    n_jobs: 1
    sampler:
      _target_: optuna.samplers.TPESampler
      seed: 0
    params:
      exploration.scale: choice(0.03, 0.1, 0.3, 1.0)
      exploration.episode_cap: choice(0.5, 0.9)
