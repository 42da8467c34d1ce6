# Issue 34, study 2: the paper's upper row as published. No learner has HER or PER: RBF-DQN
# under epsilon-greedy exploration with a plain buffer against stable-baselines3's own TD3, SAC
# and PPO at SB3's defaults. Question, endpoints, budget and what counts as reproducing the
# paper: results/upper_row/PLAN.md. Differences from the paper's protocol, and why:
# - Reach Target (0.05 m), Toilet Seat Down and Open Drawer: the tasks where plain learners made
#   progress in cpu_ablation (and Reach Target, the paper's first task). 3 seeds, 1000 episodes
#   of at most 100 steps (paper: 3000 of 200): the budget.
# - RBF-DQN at CPU scale, cpu_ablation's plain rbf_dqn (100 centroids, [256, 256], 60 updates
#   of batch 128 per episode; paper: 500 centroids, 512 wide, 1000 updates of 256, about 130 s
#   an episode here) with cpu_study's epsilon schedule 1/episode^(1/5) (ours, see README).
# - SB3's TD3 with N(0, 0.1) exploration noise, the TD3 paper's (SB3 adds none by default), as
#   configs/baselines.yaml; everything else at SB3 2.4.1's defaults, including gamma 0.99 and no
#   input normalisation.
# - The continuous gripper action of cpu_study and cpu_ablation (paper: RLBench's discrete one),
#   so that the plain learners' progress in cpu_ablation carries over.
name: upper_row
out: runs/upper_row
tasks: [reach_target, toilet_seat_down, open_drawer]
task_settings:
  reach_target: {eps: 0.05}
seeds: 3
episodes: 1000
max_steps: 100
eval: {every: 20, episodes: 10}
checkpoint_every: 50
save_episodes: {train_every: 100, eval: true}
variants:
  rbf_dqn_epsilon:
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
      exploration: epsilon_greedy
      epsilon_power: 5.0
      buffer: {capacity: 200000}
  sb3_td3:
    algorithm: td3
    implementation: sb3
    hyperparameters:
      action_noise: {type: normal, sigma: 0.1}
  sb3_sac:
    algorithm: sac
    implementation: sb3
  sb3_ppo:
    algorithm: ppo
    implementation: sb3
report: {threshold: 0.8, baseline: rbf_dqn_epsilon, window: 5, resamples: 10000, bootstrap_seed: 0}
