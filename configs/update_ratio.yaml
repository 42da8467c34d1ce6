# Issue 34, study 3: does the update ratio, rather than the learner, explain "a third of the
# episodes"? The paper's RBF-DQN runs about 5 gradient steps per env step (1000 of batch 256 per
# 200-step episode), SB3's TD3 and SAC one. Push Button with HER (future, k = 4), 3 seeds, 1000
# episodes of at most 100 steps. Question, endpoints, budget: results/update_ratio/PLAN.md.
# - rbf_dqn_her_x5: cpu_study's RBF-DQN+HER at the paper's ratio, 5 updates per env step at our
#   batch of 128 (500 per episode of 100 steps).
# - td3_her_x1, sac_her_x1: cpu_study's TD3+HER and SAC+HER at SB3's default ratio, one update
#   of batch 128 per env step (train_freq 1, gradient_steps 1).
# - rbf_dqn_her: cpu_study's RBF-DQN+HER at its shared budget (0.6 updates per env step), key
#   for key, so the report's ratios to rbf_dqn_her_x5 include what the extra updates buy
#   RBF-DQN; its runs must equal the first 1000 episodes of
#   results/long_her/push_button/rbf_dqn_her/seed0-2 byte for byte (train.csv and eval.csv
#   without wall_seconds), with OPENBLAS_CORETYPE=Haswell as there. TD3+HER and SAC+HER at the
#   shared budget are long_her's push_button runs (5 seeds, 1500 episodes): not rerun.
name: update_ratio
out: runs/update_ratio
tasks: [push_button]
seeds: 3
episodes: 1000
max_steps: 100
eval: {every: 20, episodes: 10}
checkpoint_every: 25
save_episodes: {train_every: 100, eval: true}
variants:
  rbf_dqn_her_x5:
    algorithm: rbf_dqn
    hyperparameters:
      num_centroids: 100
      beta: 1.0
      lr: 3.0e-4
      lr_location: 3.0e-5
      value_hidden: [256, 256]
      location_hidden: [256]
      updates_per_episode: 500
      batch_size: 128
      learning_starts: 1000
      gamma: 0.95
      double_q: true
      exploration: gaussian
      noise_std: 0.2
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
  td3_her_x1:
    algorithm: td3
    hyperparameters:
      gamma: 0.95
      batch_size: 128
      train_freq: 1
      gradient_steps: 1
      learning_starts: 1000
      net_arch: [256, 256]
      tau: 0.05
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
  sac_her_x1:
    algorithm: sac
    hyperparameters:
      gamma: 0.95
      lr: 1.0e-3
      batch_size: 128
      train_freq: 1
      gradient_steps: 1
      learning_starts: 1000
      net_arch: [256, 256]
      tau: 0.05
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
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
report: {threshold: 0.8, baseline: rbf_dqn_her_x5, window: 5, resamples: 10000, bootstrap_seed: 0}
