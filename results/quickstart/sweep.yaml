# Quick start: a small study that finishes in a few minutes on a 2-core machine and shows
# learning curves. Reach Target with a relaxed threshold (eps 0.05 m instead of the paper's
# 0.01), 50-step episodes, small networks; RBF-DQN, TD3 and SAC, all with HER (future, k = 4),
# against a uniform random policy; 3 seeds, 400 episodes.
#   scripts/quickstart.sh          (or: runner sweep configs/quickstart.yaml)
#   then look at runs/quickstart/report/summary.md and figure.png
name: quickstart
out: runs/quickstart
tasks: [reach_target]
seeds: 3
episodes: 400
max_steps: 50
eps: 0.05
eval: {every: 10, episodes: 10}
checkpoint_every: 50
save_episodes: {train_every: 50, eval: true}
variants:
  rbf_dqn_her:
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
      buffer: {capacity: 100000, her: {strategy: future, k: 4}}
  td3_her:
    algorithm: td3
    hyperparameters:
      gamma: 0.95
      net_arch: [64, 64]
      tau: 0.05
      learning_starts: 1000
      buffer: {capacity: 100000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
  sac_her:
    algorithm: sac
    hyperparameters:
      gamma: 0.95
      net_arch: [64, 64]
      tau: 0.05
      learning_starts: 1000
      ent_coef_init: 0.05
      buffer: {capacity: 100000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
  random:
    algorithm: random
report: {threshold: 0.8, baseline: rbf_dqn_her, window: 5}
