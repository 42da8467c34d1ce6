task: reach_target
variant: td3_ours_fetch
algorithm: td3
seed: 3
episodes: 400
max_steps: 50
eps: 0.05
gripper: continuous
reward: minus_one_zero
success_ends_episode: false
achieved_goal_in_observation: true
eval:
  every: 10
  episodes: 10
checkpoint_every: 50
save_episodes:
  train_every: 0
  eval: false
monitor:
  tensorboard: false
  collapse_factor: 2.0
hyperparameters:
  lr: 0.001
  gamma: 0.95
  tau: 0.05
  batch_size: 256
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 1
  policy_delay: 2
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  exploration_noise: 0.1
  net_arch:
  - 64
  - 64
  n_critics: 2
  adam_eps: 1e-8
  buffer:
    capacity: 100000
    per: null
    her:
      strategy: future
      k: 4
      relabelled_done: env
  normalize:
    enabled: true
    clip: 10.0
