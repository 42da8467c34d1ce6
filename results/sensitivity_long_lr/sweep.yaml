# Do the slower learning rates stay stable past 1000 episodes? (issue 17, after
# configs/sensitivity_long.yaml.) In configs/sensitivity.yaml, lr 1e-4 with lr_location 1e-5 or
# 3e-6 kept all 3 seeds of RBF-DQN+HER on Reach Target stable for 1000 episodes, as tau 0.001
# did; sensitivity_long then found tau 0.001 only postponed the collapse (seed 0 fell after
# episode 1620). This runs sensitivity's two lr 1e-4 variants (same names, seeds and settings)
# for 2000 episodes; nothing depends on the budget, so their first 1000 episodes are those of
# sensitivity's runs. lr_location 3e-6 (the steadier at 1000 episodes) runs first.
# Cost: 6 runs, each expected to take about as long as sensitivity_long's (1093-1315 s).
name: sensitivity_long_lr
out: runs/sensitivity_long_lr
tasks: [reach_target]
task_settings:
  reach_target: {eps: 0.05}
seeds: 3
episodes: 2000
max_steps: 100
eval: {every: 20, episodes: 10}
checkpoint_every: 50
save_episodes: {train_every: 100, eval: true}
variants:
  lr:
    algorithm: rbf_dqn
    hyperparameters:
      num_centroids: 100
      beta: 1.0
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
    grid: {lr: [1.0e-4], lr_location: [3.0e-6, 1.0e-5]}
report: {threshold: 0.8, window: 5, resamples: 10000, bootstrap_seed: 0}
