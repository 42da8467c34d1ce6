task: reach_target
variant: sac_ours_matched_squash
algorithm: sac
seed: 4
episodes: 400
max_steps: 50
eps: 0.05
gripper: continuous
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
  lr: 0.0003
  gamma: 0.95
  tau: 0.05
  batch_size: 256
  learning_starts: 1000
  train_freq: 1
  gradient_steps: 1
  net_arch:
  - 64
  - 64
  n_critics: 2
  ent_coef: auto
  ent_coef_init: 0.05
  target_entropy: auto
  target_update_interval: 1
  log_std_min: -20.0
  log_std_max: 2.0
  adam_eps: 1e-8
  squash_correction: sb3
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
