# Issue 15 goal 4: does bf16 change what a study concludes? RBF-DQN+HER with the quick start's
# settings (configs/quickstart.yaml: Reach Target, eps 0.05, 50-step episodes, 400 episodes)
# and on Push Button (100-step episodes, 1000 episodes, as configs/cpu_study.yaml), layer
# products in f32 and in bf16 (`precision`), 5 seeds each (issue 35 asks for 3; raised before the
# first run, results/precision/PLAN.md). Compare the final success and
# episodes-to-threshold intervals in the report.
#   runner sweep configs/precision.yaml
# Run it where `runner bench agent rbf_dqn` shows bf16 hardware: on a CPU without AMX or
# AVX512-BF16 bf16 is emulated and much slower than f32. Ran 2026-12-24 on an AVX512-BF16 CPU:
# results/precision/ (its sweep.yaml is this file as it ran, before this paragraph changed).
name: precision
out: runs/precision
tasks: [reach_target, push_button]
task_settings:
  reach_target: {eps: 0.05, max_steps: 50, episodes: 400}
  push_button: {max_steps: 100, episodes: 1000}
seeds: 5
episodes: 400
max_steps: 50
eval: {every: 10, episodes: 10}
checkpoint_every: 50
save_episodes: {train_every: 50, eval: true}
variants:
  rbf_dqn_her_f32:
    algorithm: rbf_dqn
    hyperparameters:
      num_centroids: 50
      beta: 1.0
      lr: 1.0e-3
      lr_location: 1.0e-4
      value_hidden: [64, 64]
      location_hidden: [64]
      updates_per_episode: 50
      batch_size: 64
      learning_starts: 64
      gamma: 0.95
      precision: f32
      buffer: {capacity: 100000, her: {strategy: future, k: 4}}
  rbf_dqn_her_bf16:
    algorithm: rbf_dqn
    hyperparameters:
      num_centroids: 50
      beta: 1.0
      lr: 1.0e-3
      lr_location: 1.0e-4
      value_hidden: [64, 64]
      location_hidden: [64]
      updates_per_episode: 50
      batch_size: 64
      learning_starts: 64
      gamma: 0.95
      precision: bf16
      buffer: {capacity: 100000, her: {strategy: future, k: 4}}
report: {threshold: 0.8, baseline: rbf_dqn_her_f32, window: 5}
