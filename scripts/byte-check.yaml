# scripts/byte-check.sh's sweep: every learner and buffer kind on every task for a few short
# episodes, with checkpoints, saved episodes and evaluations, so that a restructuring that
# changes any output byte shows up. Not a study: far too short to learn anything.
name: byte_check
out: runs/byte_check
tasks: [reach_target, push_button, toilet_seat_down, open_drawer, pick_and_lift]
seeds: 1
episodes: 6
max_steps: 20
eval: {every: 3, episodes: 2}
checkpoint_every: 2
save_episodes: {train_every: 2, eval: true}
variants:
  rbf_dqn_her_per:
    algorithm: rbf_dqn
    hyperparameters:
      num_centroids: 8
      value_hidden: [16]
      location_hidden: [16]
      updates_per_episode: 4
      batch_size: 16
      learning_starts: 32
      double_q: true
      buffer: {capacity: 1000, her: {strategy: future, k: 4}, per: {alpha: 0.6, beta0: 0.4}}
  rbf_dqn_eps:
    algorithm: rbf_dqn
    hyperparameters:
      num_centroids: 8
      value_hidden: [16]
      location_hidden: [16]
      updates_per_episode: 4
      batch_size: 16
      learning_starts: 32
      exploration: epsilon_greedy
  td3_her:
    algorithm: td3
    hyperparameters:
      net_arch: [16, 16]
      batch_size: 16
      learning_starts: 32
      buffer: {capacity: 1000, her: {strategy: final}}
      normalize: {enabled: true}
  sac_her:
    algorithm: sac
    hyperparameters:
      net_arch: [16, 16]
      batch_size: 16
      learning_starts: 32
      buffer: {capacity: 1000, her: {strategy: future, k: 2}}
      normalize: {enabled: true}
  ppo:
    algorithm: ppo
    hyperparameters: {pi_net: [16], vf_net: [16], n_steps: 40, batch_size: 20, n_epochs: 2}
  # With HER: relabelled goals give rewards, so the loss and its gradients are not all zero
  # (without, a zero head and zero targets leave CQN's numerics out of the check).
  cqn:
    algorithm: cqn
    hyperparameters:
      {preset: cqn, hidden: [16, 16], batch_size: 16, learning_starts: 32,
       buffer: {her: {strategy: future, k: 4}}}
  decqn:
    algorithm: cqn
    hyperparameters:
      {preset: decqn, hidden: [16, 16], batch_size: 16, learning_starts: 32,
       buffer: {her: {strategy: future, k: 4}}}
  random:
    algorithm: random
report: {threshold: 0.5, baseline: rbf_dqn_her_per, window: 2, resamples: 200}
