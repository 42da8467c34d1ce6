# The paper's question at CPU scale: does RBF-DQN need fewer episodes than TD3, SAC and PPO?
# Reach Target and Push Button, 3 seeds, 1000 episodes of at most 100 steps; fits one 2-core
# workstation overnight (see README, "Configs", for the measured cost).
# Differences from the paper's protocol, and why:
# - 100-step episodes (paper: 200) and 1000 episodes (paper: 3000): the budget.
# - Reach Target succeeds within 0.05 m (paper: 0.01 m); Push Button is exact (button pressed).
# - Smaller learners: RBF-DQN with 100 centroids (paper 500), 256-wide layers (paper 512), 100
#   updates per episode (paper 1000); the paper's settings cost ~170 s per episode here.
# - Goal-environment settings for the off-policy learners (as rl-baselines3-zoo uses with HER):
#   HER (future, k = 4), gamma 0.95, batch 256, 1000 warm-up transitions; TD3 and SAC also with
#   tau 0.05 and input normalisation. RBF-DQN keeps its tau 0.005 and raw inputs (with tau 0.05
#   and normalisation its Q-values diverged in our trials) and uses beta 1, lr 3e-4 / 3e-5, a
#   double-Q target and Gaussian exploration (std 0.2) instead of epsilon-greedy (epsilon
#   1/episode^(1/5) is still 0.25 at episode 1000 and almost never pressed the button).
# - PPO: stable-baselines3 defaults with input normalisation (no HER: it is on-policy).
# - CQN and DecQN (appended after the study was first run; the `cqn` learner's presets, README
#   "Learners"): the same goal-environment settings as TD3 and SAC (HER future k = 4, gamma
#   0.95, batch 256, 1000 warm-up transitions, normalisation) and 256-wide layers like theirs;
#   everything else is the preset's.
name: cpu_study
out: runs/cpu_study
tasks: [reach_target, push_button]
task_settings:
  reach_target: {eps: 0.05}
seeds: 3
episodes: 1000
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
      updates_per_episode: 100
      batch_size: 256
      learning_starts: 1000
      gamma: 0.95
      double_q: true
      exploration: gaussian
      noise_std: 0.2
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
  td3_her:
    algorithm: td3
    hyperparameters:
      gamma: 0.95
      batch_size: 256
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
      batch_size: 256
      learning_starts: 1000
      net_arch: [256, 256]
      tau: 0.05
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
  ppo:
    algorithm: ppo
    hyperparameters:
      normalize: {enabled: true}
  cqn_her:
    algorithm: cqn
    hyperparameters:
      preset: cqn
      gamma: 0.95
      batch_size: 256
      learning_starts: 1000
      hidden: [256, 256]
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
  decqn_her:
    algorithm: cqn
    hyperparameters:
      preset: decqn
      gamma: 0.95
      batch_size: 256
      learning_starts: 1000
      hidden: [256, 256]
      buffer: {capacity: 200000, her: {strategy: future, k: 4}}
      normalize: {enabled: true}
report: {threshold: 0.8, baseline: rbf_dqn_her, window: 5}
