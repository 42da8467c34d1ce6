# Is the slower target network's stability lasting or only later? (issue 17, after
# configs/sensitivity.yaml.) There, tau 0.001 kept all 3 seeds of RBF-DQN+HER stable on Reach
# Target for 1000 episodes, but it also learned slower: its smoothed success first reached 1.0
# at episodes 580-680 (base's seeds: 400-580), and the collapses seen began (last evaluation within
# 0.05 of the peak) up to 300 episodes after a run first reached 1.0 (results/check_claims.txt), so one as late would fall near episode 1000. This runs the
# same variant (same name, seeds and settings) for 2000 episodes; nothing depends on the
# budget, so its first 1000 episodes are those of sensitivity's runs.
# Cost: 3 runs, measured 1093-1315 s each, 1.03 run-hours, 41 minutes on 2 cores (commit
# 89d46ef, 2026-12-18, results/sensitivity_long/).
name: sensitivity_long
out: runs/sensitivity_long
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
  tau:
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
    grid: {tau: [0.001]}
report: {threshold: 0.8, window: 5, resamples: 10000, bootstrap_seed: 0}
