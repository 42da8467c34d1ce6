# The paper's ablation (its lower row) at CPU scale: RBF-DQN, +HER (final + future, k = 4),
# +PER, +HER+PER on all five tasks, 3 seeds: 60 runs. Cost: 7.95 run-hours measured at commit
# 19d0e1b, 4.0 hours on 2 cores (README, "Configs"; results in results/cpu_ablation/).
# Differences from the paper's protocol (configs/ablation.yaml), and why:
# - 500 episodes of at most 100 steps (paper: 3000 of 200): the budget.
# - The small learner of configs/cpu_study.yaml (100 centroids, 256-wide layers; paper 500,
#   512), with cpu_study's 60 updates of batch 128 per episode (paper 1000 of 256): the budget.
# - cpu_study's RBF-DQN settings otherwise (beta 1, lr 3e-4 / 3e-5, gamma 0.95, double-Q
#   target, Gaussian exploration std 0.2, 1000 warm-up transitions): the paper's settings cost
#   about 130 s per episode here, and cpu_study's are the ones measured to learn on this
#   machine (README, "Configs"); its ablation then varies only the buffer.
# - Reach Target succeeds within 0.05 m (paper: 0.01 m), as in cpu_study.
# - HER final + k = 4 future goals and PER alpha 0.1, beta0 0.4 with the authors' linspace
#   schedule and no IS weights: as configs/ablation.yaml (see its sources).
name: cpu_ablation
out: runs/cpu_ablation
tasks: [reach_target, push_button, toilet_seat_down, open_drawer, pick_and_lift]
task_settings:
  reach_target: {eps: 0.05}
seeds: 3
episodes: 500
max_steps: 100
eval: {every: 20, episodes: 10}
checkpoint_every: 50
save_episodes: {train_every: 100, eval: true}
# Every variant is the same learner (merged from rbf_dqn's anchor `&learner`); only buffer differs.
variants:
  rbf_dqn:
    algorithm: rbf_dqn
    hyperparameters:
      <<: &learner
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
      buffer:
        capacity: 200000
  rbf_dqn_her:
    algorithm: rbf_dqn
    hyperparameters:
      <<: *learner
      buffer:
        capacity: 200000
        her: &her {strategy: final_future, k: 4}
  rbf_dqn_per:
    algorithm: rbf_dqn
    hyperparameters:
      <<: *learner
      buffer:
        capacity: 200000
        per: &per {alpha: 0.1, beta0: 0.4, beta_schedule: authors_linspace, beta_steps: 10, apply_is_weights: false}
  rbf_dqn_her_per:
    algorithm: rbf_dqn
    hyperparameters:
      <<: *learner
      buffer:
        capacity: 200000
        her: *her
        per: *per
report: {threshold: 0.8, baseline: rbf_dqn, window: 5, resamples: 10000, bootstrap_seed: 0}
