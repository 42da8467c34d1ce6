# With HER for every off-policy learner, at CPU scale: does RBF-DQN+HER need fewer episodes than
# TD3+HER, SAC+HER and PPO? (Not the paper's upper row, where no learner has HER.) All five tasks, 3 seeds, 500 episodes of at most 100 steps: 75 runs, 5.5
# run-hours measured at commit 19d0e1b (2.8 hours on 2 cores; README, "Configs").
# Differences from the paper's protocol, and why:
# - 500 episodes of at most 100 steps (paper: 3000 of 200): the budget (issue 17: at most 8
#   core-hours). 100 steps is about twice what the scripted oracles need (Push Button 46,
#   Toilet Seat Down 49 on average; tests/env/tasks.rs).
# - Reach Target succeeds within 0.05 m (paper: 0.01 m); the other tasks use RLBench's tests.
# - One update budget for every off-policy learner: 60 gradient steps of batch 128 per 100 env
#   steps (RBF-DQN: 60 per episode; TD3 and SAC: 3 every 5 steps). The paper runs each
#   learner's own defaults (RBF-DQN 1000 updates of 256 per episode); equal compute keeps the
#   comparison about the algorithm, and it is what fits the budget. configs/cpu_ablation.yaml
#   uses the same RBF-DQN with the paper's HER (final + future) instead of future only.
# - Smaller learners: RBF-DQN with 100 centroids (paper 500) and 256-wide layers (paper 512).
# - Goal-environment settings for the off-policy learners (as rl-baselines3-zoo uses with HER):
#   HER (future, k = 4), gamma 0.95, 1000 warm-up transitions; TD3 and SAC also with tau 0.05
#   and input normalisation. RBF-DQN keeps its tau 0.005 and raw inputs (with tau 0.05 and
#   normalisation its Q-values diverged in our trials) and uses beta 1, lr 3e-4 / 3e-5 and a
#   double-Q target.
# - Two RBF-DQN variants: rbf_dqn_her explores with Gaussian noise (std 0.2), tuned here;
#   rbf_dqn_her_epsilon explores epsilon-greedily, epsilon = 1/episode^(1/5) (our schedule, see
#   README)
#   (still 0.29 at episode 500).
# - PPO: stable-baselines3 defaults with input normalisation (no HER: it is on-policy).
# - CQN and DecQN are not in this study (they are in configs/baselines.yaml): at this budget
#   their 30 runs would add about 2.5 core-hours, over the 8.
name: cpu_study
out: runs/cpu_study
tasks: [reach_target, push_button, toilet_seat_down, open_drawer, pick_and_lift]
task_settings:
  reach_target: {eps: 0.05}
seeds: 3
episodes: 500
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
  rbf_dqn_her_epsilon:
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
  ppo:
    algorithm: ppo
    hyperparameters:
      normalize: {enabled: true}
report: {threshold: 0.8, baseline: rbf_dqn_her, window: 5}
