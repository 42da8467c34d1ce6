# Why RBF-DQN+HER collapses (issue 17): a sensitivity study on Reach Target around the RBF-DQN+HER
# of configs/cpu_study.yaml, one suspect at a time, 3 seeds each. Its runs are twice as long
# as cpu_study's (1000 episodes): the collapse seen before (smoothed success rising, then
# falling as the TD loss grows) came late, after 600-850 episodes of 100 updates of batch 256
# (cpu_study before its five-task rework, README "Results"). `base` is cpu_study's
# rbf_dqn_her exactly; every other variant changes one suspect with everything else as in base:
# - lr (value head; base 3e-4) and lr_location (base 3e-5), crossed: 4 variants;
# - beta, the RBF temperature (base 1): 0.3 and 3;
# - tau, the Polyak coefficient (base 0.005): 0.001 and 0.02;
# - max_grad_norm, gradient-norm clipping of both heads (base: none): 1 and 10;
# - loss: Huber (delta 1) instead of the squared TD error;
# - goal_copy: the input before HER-consistent observations (commit 3cb6611): the
#   observation ends with a copy of the episode's goal, which a relabelled goal contradicts
#   (`goal_in_observation: true`; the copy is what Reach Target's observation held then).
# Cost: 13 variants x 3 seeds = 39 runs, measured 545-834 s each, 6.90 run-hours, about 3.6
# hours on 2 cores (commit 89d46ef, 2026-12-18, results/sensitivity/), resumable over several
# sittings (scripts/publish-study.sh). Variants run in file order,
# the one-run suspects first, so a partial study covers as many suspects as it can.
name: sensitivity
out: runs/sensitivity
tasks: [reach_target]
task_settings:
  reach_target: {eps: 0.05}
seeds: 3
episodes: 1000
max_steps: 100
eval: {every: 20, episodes: 10}
checkpoint_every: 50
save_episodes: {train_every: 100, eval: true}
# Each variant is base's learner (merged from base's anchors: `&rbf` without beta and the two
# learning rates, `&base` with them) minus its grid keys.
variants:
  base:
    algorithm: rbf_dqn
    hyperparameters: &base
      <<: &rbf
        num_centroids: 100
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
      beta: 1.0
      lr: 3.0e-4
      lr_location: 3.0e-5
  goal_copy:
    algorithm: rbf_dqn
    goal_in_observation: true
    hyperparameters: *base
  huber:
    algorithm: rbf_dqn
    hyperparameters: *base
    grid: {loss: [huber]}
  clip:
    algorithm: rbf_dqn
    hyperparameters: *base
    grid: {max_grad_norm: [1.0, 10.0]}
  tau:
    algorithm: rbf_dqn
    hyperparameters: *base
    grid: {tau: [0.001, 0.02]}
  beta:
    algorithm: rbf_dqn
    hyperparameters: {<<: *rbf, lr: 3.0e-4, lr_location: 3.0e-5}
    grid: {beta: [0.3, 3.0]}
  lr:
    algorithm: rbf_dqn
    hyperparameters: {<<: *rbf, beta: 1.0}
    grid: {lr: [1.0e-4, 3.0e-5], lr_location: [1.0e-5, 3.0e-6]}
report: {threshold: 0.8, baseline: base, window: 5, resamples: 10000, bootstrap_seed: 0}
