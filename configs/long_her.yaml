# Issue 34, study 1: the three tasks cpu_study left undecided, run long enough to decide. With
# HER for every off-policy learner and cpu_study's shared update budget, does RBF-DQN+HER need a
# third of the episodes of TD3+HER and SAC+HER on Push Button, Toilet Seat Down and Open Drawer?
# (Not the paper's upper row, where no learner has HER.) The question, endpoints, budget and
# what counts as reproducing the paper: results/long_her/PLAN.md.
# - 1500 episodes of at most 100 steps (cpu_study: 500), 5 seeds (cpu_study: 3).
# - rbf_dqn_her, td3_her and sac_her are cpu_study's variants, key for key: nothing depends on
#   the episode budget, so seeds 0-2 must reproduce cpu_study's first 500 episodes byte for byte
#   where OpenBLAS uses the same kernels (cpu_study ran on an AVX2 CPU: run this with
#   OPENBLAS_CORETYPE=Haswell, as results/long_her/ does on every machine).
# - rbf_dqn_her_stable: the setting the sensitivity studies found stable over 2000 episodes on
#   Reach Target (lr 1e-4, lr_location 3e-6; results/sensitivity_long_lr/).
# - cqn_her, decqn_her: the cqn learner's two presets (configs/baselines.yaml), at the same
#   budget and goal settings as td3_her: 3 updates of batch 128 every 5 env steps, 1000 warm-up
#   transitions, gamma 0.95, [256, 256] layers (presets: 512 x 2), HER future k = 4.
name: long_her
out: runs/long_her
tasks: [push_button, toilet_seat_down, open_drawer]
seeds: 5
episodes: 1500
max_steps: 100
eval: {every: 20, episodes: 10}
checkpoint_every: 50
save_episodes: {train_every: 100, eval: true}
variants:
  rbf_dqn_her:
    algorithm: rbf_dqn
    hyperparameters:
      num_centroids: 100
      beta: 1.0
      lr: 3.0e-4
      lr_location: 3.0e-5
      value_hidden: [256, 256]
      location_hidden: [256]
      updates_per_episode: 60
      batch_size: 128
      learning_starts: 1000
      gamma: 0.95
      double_q: true
      exploration: gaussian
      noise_std: 0.2
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
  rbf_dqn_her_stable:
    algorithm: rbf_dqn
    hyperparameters:
      num_centroids: 100
      beta: 1.0
      lr: 1.0e-4
      lr_location: 3.0e-6
      value_hidden: [256, 256]
      location_hidden: [256]
      updates_per_episode: 60
      batch_size: 128
      learning_starts: 1000
      gamma: 0.95
      double_q: true
      exploration: gaussian
      noise_std: 0.2
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
  td3_her:
    algorithm: td3
    hyperparameters:
      gamma: 0.95
      batch_size: 128
      train_freq: 5
      gradient_steps: 3
      learning_starts: 1000
      net_arch: [256, 256]
      tau: 0.05
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
  sac_her:
    algorithm: sac
    hyperparameters:
      gamma: 0.95
      lr: 1.0e-3
      batch_size: 128
      train_freq: 5
      gradient_steps: 3
      learning_starts: 1000
      net_arch: [256, 256]
      tau: 0.05
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
  cqn_her:
    algorithm: cqn
    hyperparameters:
      preset: cqn
      hidden: [256, 256]
      gamma: 0.95
      batch_size: 128
      train_freq: 5
      gradient_steps: 3
      learning_starts: 1000
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
  decqn_her:
    algorithm: cqn
    hyperparameters:
      preset: decqn
      hidden: [256, 256]
      gamma: 0.95
      batch_size: 128
      train_freq: 5
      gradient_steps: 3
      learning_starts: 1000
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
report: {threshold: 0.8, baseline: rbf_dqn_her, window: 5, resamples: 10000, bootstrap_seed: 0}
